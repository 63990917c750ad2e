"""Training and publishing the 2D pose CNN on synthetic and shard frames.

What ``rpose train2d`` and ``rpose publish2d`` do, as functions:
:func:`train_detector` gathers training frames (shard folders, the embedded
tiny sets, synthetic frames generated on the fly), prepares them and runs
:func:`rposelib.pose2d.train.train`; :func:`publish_detector` writes the
model-only copy that ``data/pose2d/`` ships, with grouping thresholds and the
flip test tuned on fresh synthetic frames.

Under ``torchrun`` (:mod:`rposelib.distributed`) :func:`train_detector` joins the
process group, each rank generates its share of the ``synth`` frames and the ranks
exchange them (so every rank holds the whole training set, in the order one
process would make it), a ``cache`` is written by rank 0 only, and only rank 0
prints.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rposelib import distributed
from rposelib.checkpoints import (
    PRECISIONS,
    load_checkpoint,
    save_checkpoint,
    storage_flags,
    store_weights,
)
from rposelib.config import torch_device
from rposelib.datasets.shards import frames_from_spec
from rposelib.errors import ConfigError
from rposelib.experiments.synthetic import parse_synth_spec, synth_frames
from rposelib.frames import Frame
from rposelib.pose2d.detector import INPUT_SCALE_RANGE, Detector
from rposelib.pose2d.train import (
    Sample,
    TrainConfig,
    evaluate_detector,
    load_samples,
    prepare_samples,
    save_samples,
    train,
)
from rposelib.pose2d.tuning import tune_grouping
from rposelib.synth import iter_frames

__all__ = ["synth_samples", "train_detector", "publish_detector", "PRECISIONS"]


def synth_samples(
    spec: str,
    seed: int,
    input_scale: float,
    label: str,
    progress: bool = True,
    workers: int = 1,
) -> list[Sample]:
    """Training samples of the synthetic frames of ``spec`` (e.g. ``"itop:2000,panoptic:1000"``).

    Preset ``k`` of the spec draws its frames with seed ``seed + 7919 k``. Under
    ``torchrun`` every rank renders a contiguous ``1 / W`` of each preset's frames
    and the ranks exchange them: every rank returns the same list, in this order.
    Outside ``torchrun``, ``workers`` processes render the frames (the same samples
    as one process: :func:`rposelib.experiments.synthetic.synth_frames`).
    """
    where = distributed.info()
    if not where.active:
        out = []
        for k, (preset, n) in enumerate(parse_synth_spec(spec)):
            out.extend(
                prepare_samples(
                    synth_frames(preset, n, seed + 7919 * k, progress=progress, workers=workers),
                    input_scale,
                    label,
                )
            )
        return out
    mine: list[list[Sample]] = []
    for k, (preset, n) in enumerate(parse_synth_spec(spec)):
        lo = n * where.rank // where.world_size
        hi = n * (where.rank + 1) // where.world_size
        frames = iter_frames(preset, hi - lo, seed + 7919 * k, start=lo) if hi > lo else []
        mine.append(prepare_samples(frames, input_scale, label))
    parts = distributed.all_gather_objects(mine)
    return [s for k in range(len(mine)) for part in parts for s in part[k]]


def train_detector(
    cfg: TrainConfig,
    out: str | Path,
    *,
    data: Sequence[str] = (),
    synth: str | None = None,
    val: Sequence[str] = (),
    val_synth: str | None = None,
    init: str | Path | None = None,
    resume: bool = False,
    cache: str | Path | None = None,
    device: str = "cpu",
    progress: bool = True,
    command: str = "",
    workers: int = 1,
) -> tuple[Any, dict[str, Any]]:
    """Train a 2D pose CNN and write its checkpoint to ``out`` (every epoch).

    Args:
        cfg: the training configuration (architecture, epochs, input scale, ...).
        out: the checkpoint to write.
        data: shard folders or names of the embedded tiny sets.
        synth: synthetic training frames made on the fly, e.g. ``"itop:4000,panoptic:4000"``
            (seeds from ``1000 + cfg.seed``, so they never repeat the validation frames).
        val: validation shard folders or tiny sets.
        val_synth: synthetic validation frames (seed ``1 + cfg.seed``).
        init: a checkpoint to fine-tune from.
        resume: continue from ``out``'s state file.
        cache: an ``.npz`` of the prepared ``synth`` samples (made if missing).
        device: torch device.
        progress: tqdm bars.
        command: the command line, recorded in the checkpoint.
        workers: processes that render the ``synth`` frames (the same frames as one).

    Returns:
        ``(model, history)`` of :func:`rposelib.pose2d.train.train`.
    """
    if not data and not synth:
        raise ConfigError("train2d needs --data and/or --synth")
    dev = torch_device(device)  # fail before any frame is made
    with distributed.session(dev) as where:
        t0 = time.perf_counter()
        samples = []
        for spec in data:
            samples.extend(prepare_samples(frames_from_spec(spec), cfg.input_scale, cfg.label))
        if synth:
            if cache and Path(cache).is_file():
                samples.extend(load_samples(cache))
            else:
                syn = synth_samples(
                    synth, 1000 + cfg.seed, cfg.input_scale, cfg.label, progress, workers
                )
                if cache and distributed.info().is_main:
                    save_samples(cache, syn)
                samples.extend(syn)
        val_frames: dict[str, Iterable[Frame]] = {}
        for spec in val if where.is_main else ():  # only rank 0 validates
            val_frames[Path(spec).name or spec] = frames_from_spec(spec)
        if val_synth and where.is_main:
            for preset, n in parse_synth_spec(val_synth):
                val_frames[preset] = list(synth_frames(preset, n, 1 + cfg.seed, progress=progress))
        val_txt = ", ".join(f"{k}:{len(v)}" for k, v in val_frames.items()) or "none"
        distributed.main_print(
            f"train2d: {len(samples)} training frames, validation {val_txt} "
            f"(prepared in {time.perf_counter() - t0:.0f} s)",
            file=sys.stderr,
        )
        trained_on = {
            "data": list(data),
            "synth": synth,
            "val": list(val),
            "val_synth": val_synth,
            "command": command,
        }
        result = train(
            cfg,
            samples,
            val_frames,
            out=out,
            init=init,
            resume=resume,
            trained_on=trained_on,
            progress=progress,
            device=dev,
        )
        distributed.main_print(
            f"train2d: wrote {out} after {time.perf_counter() - t0:.0f} s", file=sys.stderr
        )
        return result


def publish_detector(
    src: str | Path,
    dst: str | Path,
    tune_frames: int = 0,
    tune_seed: int = 99,
    notes: dict[str, Any] | None = None,
    flip_options: Sequence[bool] = (False, True),
    presets: Sequence[str] = ("itop", "panoptic"),
    input_scale: float | None = None,
    precision: str | None = None,
) -> dict[str, Any]:
    """Publish a trained pose2d checkpoint: model only, optionally tuned grouping thresholds.

    Args:
        src: a checkpoint written by :func:`train`.
        dst: where to write the published copy (no optimiser state).
        tune_frames: if > 0, that many fresh synthetic validation frames per preset
            (seed ``tune_seed``) pick the grouping thresholds
            (:func:`rposelib.pose2d.tuning.tune_grouping`) and whether to use the
            flip test (among ``flip_options``), by the mean of the per-preset F-scores.
        tune_seed: generator seed of the tuning frames (keep it off the test seeds).
        notes: merged into the checkpoint's ``trained_on``.
        flip_options: flip-test settings tried when tuning.
        presets: synthetic presets of the tuning frames.
        input_scale: if given, the factor the depth is resized by before the CNN in the
            published copy (and while tuning), instead of the checkpoint's; recorded in
            ``trained_on["input_scale_set"]`` with the one it replaced.
        precision: how the weights of the copy are stored (loading gives float32 either
            way): ``"float32"``; ``"float16"`` (every float weight of at least 2 dimensions,
            :func:`rposelib.checkpoints.is_weight_matrix`; half the size,
            ``extra["stored_half"]``); ``"int8"`` (LZMA-packed int8 rows,
            one scale per output channel, :func:`rposelib.checkpoints.quantize_rows`, about
            a quarter of the size, ``extra["stored_int8"]``). ``None`` copies them as the
            source holds them.

    Returns:
        ``{"input_scale", "grouping", "flip_test", "val_f" (per preset), "tuning"}``.
    """
    ck = load_checkpoint(src, kind="pose2d")
    det = Detector.from_checkpoint(src)
    config = dict(ck["config"])
    table: list[tuple[dict[str, Any], float]] = []
    val_f: dict[str, float] = {}
    prov = dict(ck.get("trained_on") or {})
    if input_scale is not None:
        lo, hi = INPUT_SCALE_RANGE
        if not lo <= float(input_scale) <= hi:
            raise ConfigError(f"input_scale must lie in [{lo}, {hi}], got {input_scale!r}")
        prov["input_scale_set"] = {"from": config.get("input_scale"), "to": float(input_scale)}
        config["input_scale"] = det.input_scale = float(input_scale)
    if tune_frames > 0:
        frames = {p: list(synth_frames(p, tune_frames, tune_seed, False)) for p in presets}
        best_mean = -1.0
        for flip in flip_options:
            det.flip_test = bool(flip)
            params, tab = tune_grouping(det, [f for fs in frames.values() for f in fs])
            det.params = params
            fs = {p: evaluate_detector(det, fr).max_fscore for p, fr in frames.items()}
            table += [(dict(p, flip_test=bool(flip)), f) for p, f in tab]
            if float(np.mean(list(fs.values()))) > best_mean:
                best_mean = float(np.mean(list(fs.values())))
                config["grouping"] = params.to_dict()
                config["flip_test"] = bool(flip)
                val_f = fs
        prov["grouping_tuned_on"] = {
            "frames_per_preset": tune_frames,
            "presets": list(presets),
            "seed": tune_seed,
            "val_f": val_f,
        }
    prov.update(notes or {})
    extra = {k: v for k, v in (ck.get("extra") or {}).items() if k != "optimizer"}
    if table:  # a copy that was not tuned keeps the record of the tuning it had
        extra["grouping_tuning"] = [{"params": p, "mean_f": f} for p, f in table]
    sd = ck["state_dict"]
    if precision is not None:
        sd = store_weights(sd, precision, f"{src} [state_dict]")
    extra = storage_flags(extra, sd)  # what the file holds, whatever the source held
    save_checkpoint(dst, ck["model"], config, sd, trained_on=prov, extra=extra, kind="pose2d")
    return {
        "input_scale": config.get("input_scale"),
        "grouping": config["grouping"],
        "flip_test": bool(config.get("flip_test", False)),
        "val_f": val_f,
        "tuning": table,
    }
