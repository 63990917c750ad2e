"""Training of the 2D pose CNNs (MPM, RPM, HG) on depth frames.

The recipe follows the paper (Section IV): Adam, intermediate supervision
(the MSE of confidence maps and PAFs summed over every stage), pretraining on
synthetic depth people and fine-tuning on the real data (``init``). Each
epoch is one pass over the training frames in a random order, each frame
drawn through a fresh random augmentation (:mod:`rposelib.pose2d.augment`),
followed by a validation pass (loss on un-augmented canvases and the 2D
F-score of the full detector on the validation frames).

To keep CPU training feasible the network sees the frame resized by
``input_scale`` (:data:`~rposelib.pose2d.base.DEFAULT_INPUT_SCALE` by default)
and trains on fixed-size canvases (``canvas``) cut around a random person;
the detector applies the same resize at inference, so it stays fully
convolutional and camera independent.

Determinism: the weights come from ``seed``; the frame order and every
augmentation of epoch ``e`` from ``numpy.random.default_rng([seed, e])``, so a
run resumed from its state file continues exactly as if it had not stopped
(same number of torch threads, on CPU). A wall-clock budget
(``max_minutes``) ends training early and is the only non-deterministic knob
(with a budget, the learning-rate schedule follows whichever of the step count
and the elapsed time is further along, so the decay completes in time).

Files: ``out`` holds the model (kind ``"pose2d"``, what
:meth:`rposelib.pose2d.detector.Detector.from_checkpoint` reads, with the
training history and validation F-scores in ``extra``); ``<out stem>.state.pt``
beside it adds the optimiser state for ``resume``.

Distributed training (``torchrun``, :mod:`rposelib.distributed`): with ``W > 1``
processes the network is wrapped in DistributedDataParallel with synchronised
batch norm, each rank takes ``batch_size`` canvases per step (a global batch of
``W · batch_size``: rank ``r`` takes the ``r``-th block of the global batch in the
epoch's order, wrapping round at the end), an epoch has ``ceil(n / (W ·
batch_size))`` steps, and each canvas is augmented by its own generator
``numpy.random.default_rng([seed, epoch, 1 + p])`` (``p`` its position in the
epoch), so the result depends on the seed and the global batch, not on which rank
drew which canvas: one step of 2 ranks × ``b`` equals one step of one process with
``augment_streams=True`` × ``2b``. Only rank 0 validates, shows progress, logs and
writes files; the step losses in the history are averaged over the ranks. One
process (no ``torchrun``, or ``WORLD_SIZE=1``) trains exactly as before.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from rposelib import distributed
from rposelib.checkpoints import dequantize_rows, load_checkpoint, save_checkpoint
from rposelib.errors import CheckpointError, ConfigError, ValueRangeError
from rposelib.frames import Frame, label_mask
from rposelib.metrics.pose2d import Pose2DReport, evaluate_2d_frames
from rposelib.pose2d.augment import AugmentParams, augment_sample
from rposelib.pose2d.base import DEFAULT_INPUT_SCALE
from rposelib.pose2d.detector import Detector, resize_depth
from rposelib.pose2d.grouping import GroupingParams
from rposelib.pose2d.models import PoseCNN, build_model, model_config, normalize_depth
from rposelib.pose2d.targets import make_targets, pad_people

__all__ = [
    "TrainConfig",
    "Sample",
    "prepare_samples",
    "make_batch",
    "stage_loss",
    "evaluate_detector",
    "train",
    "state_path",
    "save_samples",
    "load_samples",
]


@dataclass
class TrainConfig:
    """Everything that defines a training run.

    Attributes:
        arch: ``"mpm"``, ``"rpm"`` or ``"hg"``.
        model: extra architecture options for :func:`build_model`.
        epochs: passes over the training frames.
        batch_size: canvases per step.
        lr: Adam learning rate; constant for the first ``decay_start`` fraction
            of the epochs, then decayed linearly to ``lr * final_lr_frac``.
        decay_start, final_lr_frac: the schedule.
        weight_decay: Adam's L2 penalty.
        canvas: training canvas ``(height, width)``, pixels of the resized frame.
        input_scale: resize factor of the full frame (also used at inference).
        sigma: Gaussian of the confidence maps, grid cells.
        paf_width: PAF half-width, grid cells.
        label: which joints get peaks (``"self"``, ``"visible"`` or ``"valid"``,
            see :func:`rposelib.pose2d.targets.label_mask`).
        augment: augmentation ranges.
        seed: the seed of weights, order and augmentation.
        threads: torch CPU threads.
        max_minutes: stop after this wall-clock budget (None = no limit).
        val_every: validate every this many epochs (and at the end).
        steps_per_epoch: cap on the steps of an epoch (None = all frames).
        pos_weight: weight of the squared error on the people's pixels relative
            to the background: pixel weight ``1 + (pos_weight - 1) * target``
            on joint channels and ``1 + (pos_weight - 1) * |PAF target|`` on
            PAFs (1 = plain MSE, OpenPose's loss; > 1 makes peaks appear in
            fewer steps).
        stop_after: end this run after this epoch (the schedule still spans
            ``epochs``; continue later with ``resume``).
        ema: decay of an exponential moving average of the weights, updated
            after every step (0 = off). When on, validation, the model file and
            the returned model use the averaged weights; the state file keeps
            the raw weights (``state_dict``) and the average (``extra["ema"]``).
            The first steps use ``min(ema, (1 + t) / (10 + t))`` at step ``t`` of
            the run so that the average forgets its starting point quickly.
    """

    arch: str = "mpm"
    model: dict[str, Any] = field(default_factory=dict)
    epochs: int = 10
    batch_size: int = 16
    lr: float = 1e-3
    decay_start: float = 0.5
    final_lr_frac: float = 0.05
    weight_decay: float = 0.0
    canvas: tuple[int, int] = (128, 160)
    input_scale: float = DEFAULT_INPUT_SCALE
    sigma: float = 1.0
    paf_width: float = 1.0
    label: str = "self"
    augment: AugmentParams = field(default_factory=AugmentParams)
    seed: int = 0
    threads: int = 2
    max_minutes: float | None = None
    val_every: int = 1
    steps_per_epoch: int | None = None
    pos_weight: float = 1.0
    stop_after: int | None = None
    ema: float = 0.0
    sync_bn: bool = True

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["canvas"] = list(self.canvas)
        d["augment"] = self.augment.to_dict()
        return d

    def lr_at(self, progress: float) -> float:
        """Learning rate at ``progress`` in [0, 1] of the run."""
        if progress <= self.decay_start:
            return self.lr
        t = (progress - self.decay_start) / max(1e-9, 1.0 - self.decay_start)
        return self.lr * (1.0 - t * (1.0 - self.final_lr_frac))


@dataclass
class Sample:
    """A frame prepared for training, already resized by the input scale.

    Attributes:
        depth: (h, w) float16 metres.
        joints: (P, J, 2) float32 pixels of ``depth``.
        labelled: (P, J) bool.
        source: a label (preset / dataset) for per-source reports.
    """

    depth: np.ndarray
    joints: np.ndarray
    labelled: np.ndarray
    source: str = ""


def prepare_samples(
    frames: Iterable[Frame], input_scale: float, label: str = "self"
) -> list[Sample]:
    """Resize frames by ``input_scale`` and keep only what training needs."""
    out: list[Sample] = []
    for f in frames:
        d = resize_depth(f.depth, input_scale).astype(np.float16)
        j = (f.joints2d().astype(np.float64) * input_scale).astype(np.float32)
        src = str(f.meta.get("preset", f.meta.get("source", f.camera.name)))
        out.append(Sample(d, j, label_mask(f, label), src))
    return out


def save_samples(path: str | Path, samples: Sequence[Sample]) -> Path:
    """Write prepared samples to one ``.npz`` (depth float16, joints, labels, sources)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    counts = np.asarray([len(s.joints) for s in samples], dtype=np.int64)
    shapes = np.asarray([s.depth.shape for s in samples], dtype=np.int64)
    arrays: dict[str, np.ndarray] = {
        "counts": counts,
        "shapes": shapes,
        "depth": np.concatenate([s.depth.ravel() for s in samples]).astype(np.float16),
        "joints": np.concatenate([s.joints for s in samples]).astype(np.float32),
        "labelled": np.concatenate([s.labelled for s in samples]).astype(bool),
        "sources": np.asarray([s.source for s in samples]),
    }
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def load_samples(path: str | Path) -> list[Sample]:
    """Read samples written by :func:`save_samples`."""
    with np.load(path, allow_pickle=False) as z:
        counts, shapes = z["counts"], z["shapes"]
        depth, joints, labelled, sources = z["depth"], z["joints"], z["labelled"], z["sources"]
    out: list[Sample] = []
    d0 = p0 = 0
    for n, (h, w), src in zip(counts, shapes, sources, strict=True):
        out.append(
            Sample(
                depth[d0 : d0 + h * w].reshape(h, w),
                joints[p0 : p0 + n],
                labelled[p0 : p0 + n],
                str(src),
            )
        )
        d0 += int(h * w)
        p0 += int(n)
    return out


def make_batch(
    samples: Sequence[Sample],
    rng: np.random.Generator | Sequence[np.random.Generator],
    cfg: TrainConfig,
    stride: int,
    augment: bool = True,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Augmented canvases and their targets.

    Args:
        samples: the frames of the batch.
        rng: one generator drawn in turn for every sample, or one generator per sample.
        cfg: canvas, augmentation and target settings.
        stride: the network's output stride.
        augment: False = no augmentation (a canvas cut around a person all the same).

    Returns:
        ``x (B, 1, H, W)`` normalised depth, ``heatmaps (B, J+1, h, w)``,
        ``pafs (B, 2L, h, w)`` (float32 tensors).
    """
    params = cfg.augment if augment else AugmentParams(enabled=False)
    ch, cw = cfg.canvas
    depth = np.zeros((len(samples), ch, cw), dtype=np.float32)
    joints, labels = [], []
    rngs = [rng] * len(samples) if isinstance(rng, np.random.Generator) else list(rng)
    if len(rngs) != len(samples):
        raise ValueRangeError(f"make_batch: {len(rngs)} generators for {len(samples)} samples")
    for i, s in enumerate(samples):
        d, j, lab = augment_sample(
            s.depth.astype(np.float32), s.joints, s.labelled, rngs[i], cfg.canvas, 1.0, params
        )
        depth[i] = d
        joints.append(j)
        labels.append(lab)
    jb, lb = pad_people(joints, labels)
    grid = ((ch + stride - 1) // stride, (cw + stride - 1) // stride)
    heat, pafs = make_targets(jb, lb, grid, stride, cfg.sigma, cfg.paf_width)
    x = torch.from_numpy(normalize_depth(depth))[:, None]
    return x, torch.from_numpy(heat), torch.from_numpy(pafs)


def stage_loss(
    outputs: list[tuple[torch.Tensor, torch.Tensor]],
    heat: torch.Tensor,
    pafs: torch.Tensor,
    pos_weight: float = 1.0,
) -> torch.Tensor:
    """Intermediate supervision: sum over stages of the (weighted) MSE of heatmaps and PAFs.

    Args:
        outputs: the model's ``[(heatmaps, pafs), ...]``.
        heat: (B, J+1, h, w) target confidence maps (background last).
        pafs: (B, 2L, h, w) target PAFs.
        pos_weight: see :class:`TrainConfig` (1 = plain MSE).
    """
    if pos_weight != 1.0:
        wh = torch.ones_like(heat)
        wh[:, :-1] += (pos_weight - 1.0) * heat[:, :-1]
        mag = torch.sqrt(pafs[:, 0::2] ** 2 + pafs[:, 1::2] ** 2)
        wp = (1.0 + (pos_weight - 1.0) * mag).repeat_interleave(2, dim=1)
    total = heat.new_zeros(())
    for h, p in outputs:
        if pos_weight == 1.0:
            total = total + torch.mean((h - heat) ** 2) + torch.mean((p - pafs) ** 2)
        else:
            total = total + torch.mean(wh * (h - heat) ** 2) + torch.mean(wp * (p - pafs) ** 2)
    return total


def evaluate_detector(
    detector: Detector, frames: Sequence[Frame], label: str = "visible"
) -> Pose2DReport:
    # scoring uses the visible joints whatever rule the targets used
    """2D protocol (:func:`rposelib.metrics.pose2d.evaluate_2d_frames`) of a detector."""
    preds = detector.detect_frames(frames)
    return evaluate_2d_frames(preds, frames, label=label)


def state_path(out: str | Path) -> Path:
    """The resume file beside a model checkpoint: ``x.pt`` -> ``x.state.pt``."""
    out = Path(out)
    return out.with_name(out.stem + ".state.pt")


@torch.no_grad()
def _ema_update(avg: PoseCNN, model: PoseCNN, decay: float) -> None:
    """``avg <- decay * avg + (1 - decay) * model`` over parameters and float buffers.

    Integer buffers (BatchNorm's step counter) are copied.
    """
    for a, m in zip(avg.state_dict().values(), model.state_dict().values(), strict=True):
        if a.dtype.is_floating_point:
            a.lerp_(m, 1.0 - decay)
        else:
            a.copy_(m)


def _grouping_for(cfg: TrainConfig) -> GroupingParams:
    return GroupingParams()


def train(
    cfg: TrainConfig,
    train_samples: Sequence[Sample],
    val_frames: dict[str, Sequence[Frame]] | None = None,
    out: str | Path | None = None,
    init: str | Path | None = None,
    resume: bool = False,
    trained_on: dict[str, Any] | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
    device: str | torch.device = "cpu",
    augment_streams: bool | None = None,
) -> tuple[PoseCNN, dict[str, Any]]:
    """Train a pose CNN (in one process, or on every rank of a ``torchrun`` world).

    Args:
        cfg: the run's settings.
        train_samples: prepared training frames (:func:`prepare_samples`).
        val_frames: named validation sets of full frames (e.g. per preset);
            each gets its F-score every ``cfg.val_every`` epochs.
        out: model checkpoint written after every epoch (and its state file).
        init: a checkpoint to start from (fine-tuning); its architecture wins.
        resume: continue from ``state_path(out)`` if it exists.
        trained_on: provenance stored in the checkpoint.
        progress: show tqdm bars.
        log: where per-epoch lines go (None = silent).
        device: where the network trains (``"cpu"``, ``"cuda"``, ...); batches are
            made on the CPU, checkpoints are written from CPU copies and the returned
            model is on the CPU. Under ``torchrun`` a ``cuda`` device without
            an index means this rank's GPU (``cuda:LOCAL_RANK``).
        augment_streams: draw each canvas's augmentation from its own generator
            (see the module docstring); None = only when several processes train.
            One process with ``augment_streams=True`` and batch ``W · b`` takes the
            same steps as ``W`` ranks with batch ``b``.

    Returns:
        ``(model, history)`` (the averaged weights when ``cfg.ema`` is on);
        ``history`` has per-epoch ``loss``, ``val_loss``,
        ``fscore`` (dict per validation set), ``lr``, ``seconds``, ``step`` (the
        number of training steps done when the epoch, and its validation, ended:
        an epoch can be shorter than ``steps_per_epoch``), and the loss of every
        step in ``step_loss``.
    """
    if len(train_samples) == 0:
        raise ValueRangeError("no training frames")
    if cfg.epochs < 1 or cfg.batch_size < 1:
        raise ConfigError(f"epochs and batch_size must be >= 1, got {cfg.epochs}, {cfg.batch_size}")
    if not 0.0 <= cfg.ema < 1.0:
        raise ConfigError(f"ema (weight-average decay) must be in [0, 1), got {cfg.ema}")
    where = distributed.ensure_group(device)
    world, rank = where.world_size, where.rank
    streams = where.active if augment_streams is None else bool(augment_streams)
    progress = progress and where.is_main
    torch.set_num_threads(max(1, int(cfg.threads)))
    torch.manual_seed(cfg.seed)
    say = log if log is not None and where.is_main else (lambda _m: None)
    if where.active:
        trained_on = {
            **(trained_on or {}),
            "world_size": world,
            "global_batch": world * cfg.batch_size,
        }
    model_cfg = dict(cfg.model)
    init_info = None
    if init is not None:
        ck = load_checkpoint(init, kind="pose2d")
        mc = dict(ck["config"]["model"])
        arch = mc.pop("arch")
        model = build_model(arch, **mc)
        model.load_state_dict(dequantize_rows(ck["state_dict"], f"{init} [state_dict]"))
        init_info = str(init)
    else:
        model = build_model(cfg.arch, seed=cfg.seed, **model_cfg)
    device = distributed.rank_device(device, where)
    model = model.to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    history: dict[str, list[Any]] = {
        "loss": [],
        "val_loss": [],
        "fscore": [],
        "lr": [],
        "seconds": [],
        "step": [],
        "step_loss": [],
    }
    start_epoch = 0
    if resume and out is not None and state_path(out).is_file():
        st = load_checkpoint(state_path(out), kind="pose2d-state")
        model.load_state_dict(st["state_dict"])
        opt.load_state_dict(st["extra"]["optimizer"])
        history = {k: list(v) for k, v in st["extra"]["history"].items()}
        history.setdefault("step_loss", [])
        history.setdefault("step", [])
        start_epoch = int(st["extra"]["epoch"])
        ema_state = st["extra"].get("ema")
        say(f"resumed from {state_path(out)} after epoch {start_epoch}")
        saved_world = int((st.get("trained_on") or {}).get("world_size", 1))
        if saved_world != world:
            say(
                f"warning: {state_path(out)} was written by {saved_world} process(es), this run "
                f"has {world}: the remaining epochs group their frames differently"
            )
    else:
        ema_state = None
    avg: PoseCNN | None = None
    if cfg.ema > 0:
        avg = copy.deepcopy(model).eval()
        if ema_state is not None:
            avg.load_state_dict(ema_state)
        for p in avg.parameters():
            p.requires_grad_(False)
    net = distributed.wrap_model(model, device, sync_bn=cfg.sync_bn)
    stride = int(model.stride)
    n = len(train_samples)
    steps = math.ceil(n / (cfg.batch_size * world))
    if cfg.steps_per_epoch:
        steps = min(steps, int(cfg.steps_per_epoch))
    total_steps = steps * cfg.epochs
    t_start = time.perf_counter()
    stop = False
    val_frames = val_frames or {}
    val_canvases = (
        [tuple(t.to(device) for t in b) for b in _val_batches(val_frames, cfg, stride)]
        if where.is_main
        else []
    )
    elapsed = 0.0
    for epoch in range(start_epoch, cfg.epochs):
        rng = np.random.default_rng([cfg.seed, epoch])
        torch.manual_seed(cfg.seed * 1009 + epoch)
        order = rng.permutation(n)
        model.train()
        t0 = time.perf_counter()
        losses = []
        bar = tqdm(
            range(steps), desc=f"epoch {epoch + 1}/{cfg.epochs}", disable=not progress, leave=False
        )
        for k in bar:
            prog = (epoch * steps + k) / max(1, total_steps)
            if cfg.max_minutes:
                if not where.active:
                    elapsed = time.perf_counter() - t_start
                prog = max(prog, elapsed / (60 * cfg.max_minutes))
            lr = cfg.lr_at(min(prog, 1.0))
            for g in opt.param_groups:
                g["lr"] = lr
            if streams:
                pos = distributed.global_positions(k, cfg.batch_size, rank, world, n)
                idx = order[pos]
                first = (k * world + rank) * cfg.batch_size
                gens: np.random.Generator | list[np.random.Generator] = [
                    np.random.default_rng([cfg.seed, epoch, 1 + first + j])
                    for j in range(cfg.batch_size)
                ]
            else:
                idx = order[k * cfg.batch_size : (k + 1) * cfg.batch_size]
                if len(idx) == 0:
                    idx = order[: cfg.batch_size]
                gens = rng
            x, heat, pafs = make_batch([train_samples[i] for i in idx], gens, cfg, stride)
            x, heat, pafs = x.to(device), heat.to(device), pafs.to(device)
            loss = stage_loss(net(x), heat, pafs, cfg.pos_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if avg is not None:
                t = epoch * steps + k
                _ema_update(avg, model, min(cfg.ema, (1.0 + t) / (10.0 + t)))
            if where.active:
                # one all-reduce for the ranks' losses and clocks: every rank sees the mean
                # loss and the slowest clock, so all agree on the schedule and on stopping
                slots = torch.zeros(1 + world, dtype=torch.float64)
                slots[0] = float(loss.detach())
                slots[1 + rank] = time.perf_counter() - t_start
                slots = distributed.all_reduce_sum(slots)
                losses.append(float(slots[0]) / world)
                elapsed = float(slots[1:].max())
            else:
                losses.append(float(loss.detach()))
                elapsed = time.perf_counter() - t_start
            bar.set_postfix(loss=f"{np.mean(losses[-20:]):.4f}")
            if cfg.max_minutes is not None and elapsed > 60 * cfg.max_minutes:
                stop = True
                break
        bar.close()
        history["loss"].append(float(np.mean(losses)))
        history["step_loss"].extend(losses)
        history["step"].append(len(history["step_loss"]))
        history["lr"].append(float(lr))
        history["seconds"].append(time.perf_counter() - t0)
        last = (
            stop
            or epoch == cfg.epochs - 1
            or (cfg.stop_after is not None and epoch + 1 >= cfg.stop_after)
        )
        vl, fs = float("nan"), {}
        if (epoch + 1) % max(1, cfg.val_every) == 0 or last:
            if where.is_main:
                vl, fs = _validate(avg or model, cfg, val_canvases, val_frames, device)
            vl, fs = distributed.broadcast_object((vl, fs))
        history["val_loss"].append(vl)
        history["fscore"].append(fs)
        fs_txt = ", ".join(f"F[{k}] {v:.3f}" for k, v in fs.items())
        # an epoch without validation (val_every, or no validation frames) says so, not "nan"
        val_txt = f", val loss {vl:.4f}" if np.isfinite(vl) else ", not validated"
        say(
            f"epoch {epoch + 1}/{cfg.epochs}: loss {history['loss'][-1]:.4f}{val_txt}"
            f"{', ' + fs_txt if fs_txt else ''} ({history['seconds'][-1]:.0f} s)"
        )
        if out is not None and where.is_main:
            _save(out, model, opt, cfg, history, epoch + 1, trained_on, init_info, avg)
        if stop:
            say(f"stopped after {cfg.max_minutes} min budget")
            break
        if cfg.stop_after is not None and epoch + 1 >= cfg.stop_after:
            say(f"stopped after epoch {epoch + 1} (--stop-after); continue with resume")
            break
    if where.active:
        distributed.revert_sync_batchnorm(model)
        distributed.barrier()  # rank 0's last checkpoint is on disk before anyone returns
    if avg is not None:
        return avg.cpu(), history
    model.eval()
    return model.cpu(), history


def _val_batches(
    val_frames: dict[str, Sequence[Frame]], cfg: TrainConfig, stride: int
) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    frames = [f for fs in val_frames.values() for f in fs]
    if not frames:
        return []
    samples = prepare_samples(frames, cfg.input_scale, cfg.label)
    rng = np.random.default_rng([cfg.seed, 10**6])
    return [
        make_batch(samples[i : i + cfg.batch_size], rng, cfg, stride, augment=False)
        for i in range(0, len(samples), cfg.batch_size)
    ]


@torch.no_grad()
def _validate(
    model: PoseCNN,
    cfg: TrainConfig,
    batches: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]],
    val_frames: dict[str, Sequence[Frame]],
    device: torch.device | None = None,
) -> tuple[float, dict[str, float]]:
    model.eval()
    vl = float("nan")
    if batches:
        vl = float(
            np.mean([float(stage_loss(model(x), h, p, cfg.pos_weight)) for x, h, p in batches])
        )
    det = Detector(model, cfg.input_scale, _grouping_for(cfg), device=device or "cpu")
    fs = {
        name: evaluate_detector(det, frames).max_fscore
        for name, frames in val_frames.items()
        if len(frames)
    }
    return vl, fs


def _save(
    out: str | Path,
    model: PoseCNN,
    opt: torch.optim.Optimizer,
    cfg: TrainConfig,
    history: dict[str, list[Any]],
    epoch: int,
    trained_on: dict[str, Any] | None,
    init: str | None,
    avg: PoseCNN | None = None,
) -> None:
    """The model file (the averaged weights if any) and the state file (raw weights)."""
    config = {
        "model": model_config(model),
        "input_scale": cfg.input_scale,
        "grouping": _grouping_for(cfg).to_dict(),
        "train": cfg.to_dict(),
    }
    prov = dict(trained_on or {})
    prov.update({"epochs_done": epoch, "seed": cfg.seed, "init": init})
    extra = {"history": history, "epoch": epoch}
    # save_checkpoint writes CPU copies of every tensor (model and optimiser state).
    # The state file goes first: a run stopped between the two writes leaves the state
    # ahead of the model file, never the model ahead of the state it can resume from
    # (resume then rewrites the model file at the next epoch).
    extra_state = dict(extra, optimizer=opt.state_dict())
    if avg is not None:
        extra_state["ema"] = avg.state_dict()
    save_checkpoint(
        state_path(out),
        model.arch,
        config,
        model.state_dict(),
        trained_on=prov,
        extra=extra_state,
        kind="pose2d-state",
    )
    published = avg if avg is not None else model
    save_checkpoint(
        out, model.arch, config, published.state_dict(), trained_on=prov, extra=extra, kind="pose2d"
    )


def load_history(path: str | Path) -> dict[str, Any]:
    """Training history stored in a pose2d checkpoint."""
    ck = load_checkpoint(path, kind="pose2d")
    extra = ck.get("extra") or {}
    if "history" not in extra:
        raise CheckpointError(f"{path} has no training history")
    return extra["history"]
