"""The study behind ``rpose reproduce``: every stage of the paper on the embedded data.

Stages (each timed; everything goes to ``OUT/report/``):

1. **data**: the tiny synthetic datasets in ``data/synth/`` (summary table).
2. **2D (Table 1 analogue)**: parameters and CPU frames/s of MPM, RPM and HG,
   and the 2D F-score of the shipped MPM (or one trained with ``--train2d``)
   on the synthetic test frames of both settings.
3. **3D, per setting** (``itop``: one person, Xtion; ``panoptic``: 2-5 people,
   Kinect v2): synthetic train/val/test frames, the 2D detections of the
   detector, lifting with the limb prior and with the dummy fill, cached pairs
   (``OUT/pairs``), the four regressor variants trained in the compact CPU
   setting (``OUT/regressor/<setting>/``), and the Table 2 analogue (AP@10cm and
   MPJPE per body part) with the lifted-only baseline; multi-person matching
   counts (missed people, false detections). The shipped regressors
   (``data/regressor/<setting>_*.pt``, :func:`shipped_tables`) are scored on the
   same test people beside them.
4. **cost per person**: the pipeline's time per stage on frames with 1 to 8 people.
5. **real frames** (when ``../shared/real/`` or ``--real DIR`` holds them,
   :func:`rposelib.experiments.real.real_frames_section`): the shipped models on
   real UTD-MHAD (Kinect v1) frames, AP raw and offset-free, and the people
   accepted on real ITOP (Xtion) and Panoptic (Kinect v2) frames, with overlays.
6. **notebooks**: executed into ``OUT/notebooks/`` (``--no-notebooks`` skips).
7. **report**: ``report.md`` with every table, figures (PNG), ``results.json``
   (configuration, seeds, numbers, timings).

``--itop DIR`` / ``--panoptic SEQ_DIR[,TEST_SEQ_DIR]`` run stage 3 on real data
instead of the synthetic sets (ITOP side view: train/test splits; Panoptic: a
training and a test sequence, as the paper's haggling_a3 / haggling_b3).
``--paper`` trains with the paper's settings (for a GPU).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import torch

from rposelib.config import BUILD_DIR, is_smoke
from rposelib.datasets.itop import ITOPDataset
from rposelib.datasets.panoptic import PanopticKinectSequence
from rposelib.datasets.shards import load_tiny
from rposelib.errors import ConfigError
from rposelib.experiments.book import write_index
from rposelib.experiments.costs import (
    CNN_SIZES,
    PAPER_TABLE1,
    cnn_fps,
    cost_per_people,
    format_cost_table,
)
from rposelib.experiments.detectors import train_detector
from rposelib.experiments.notebooks import NOTEBOOK_DIR, execute_notebooks
from rposelib.experiments.real import real_frames_section
from rposelib.experiments.regressors import lift_options_of
from rposelib.experiments.synthetic import SPLIT_SEEDS, Experiment, prepare_synth_experiment
from rposelib.metrics import tables_to_markdown
from rposelib.pipeline import Pipeline
from rposelib.pose2d.detector import Detector
from rposelib.pose2d.models import build_model, count_parameters
from rposelib.pose2d.train import TrainConfig, evaluate_detector
from rposelib.pose3d.lifting import LiftOptions
from rposelib.pose3d.pairs import LiftedSet, build_lifted_set, make_source
from rposelib.pose3d.prior import LimbPrior
from rposelib.pose3d.regressor import SHIPPED_DIR, VARIANTS, load_variants
from rposelib.pose3d.train import (
    COMPACT,
    PAPER,
    evaluate_lifted_set,
    train_variants,
    variant_tables,
    with_overrides,
)
from rposelib.synth import generate
from rposelib.synth.realism import reference_dir
from rposelib.viz.charts import plot_cost, plot_parts

TINY_SETS = ("itop_train", "itop_test", "panoptic_train", "panoptic_test")
SETTINGS = ("itop", "panoptic")

#: Synthetic frames per setting (train, val, test) of the default run.
DEFAULT_FRAMES = {"itop": (2500, 200, 400), "panoptic": (1000, 100, 200)}
SMOKE_FRAMES = {"itop": (120, 30, 40), "panoptic": (60, 20, 20)}


@dataclass
class StudyOptions:
    """What ``rpose reproduce`` runs (its options; see ``rpose reproduce --help``).

    Attributes:
        out: build folder (the report goes to ``out/report``).
        seed: seed of every stage.
        smoke: tiny work (as the test command).
        paper: the paper's training settings (for a GPU).
        settings: ``"itop"`` and/or ``"panoptic"``.
        detector: 2D detector checkpoint (None = the shipped one).
        train2d: train a fresh MPM first, within ``train2d_minutes``.
        itop: folder with the ITOP side-view ``.h5`` files (real data for stage 3).
        panoptic: Panoptic sequence folders ``TRAIN[,TEST]`` (real data for stage 3).
        max_real_frames: limit of real frames per split.
        real: folder of real reference frames for the "real frames" section (None =
            ``../shared/real`` beside the checkout when it exists, see
            :func:`rposelib.synth.realism.reference_dir`).
        frames: synthetic (train, val, test) frames per setting (None = the defaults).
        device: torch device of the trainings.
        no_notebooks: do not execute the notebooks.
        full_notebooks: execute them in default mode instead of the smoke mode.
    """

    out: str = str(BUILD_DIR)
    seed: int = 0
    smoke: bool = False
    paper: bool = False
    settings: list[str] = field(default_factory=lambda: list(SETTINGS))
    detector: str | None = None
    train2d: bool = False
    train2d_minutes: float = 30.0
    itop: str | None = None
    panoptic: str | None = None
    max_real_frames: int | None = None
    real: str | None = None
    frames: tuple[int, int, int] | None = None
    device: str = "cpu"
    no_notebooks: bool = False
    full_notebooks: bool = False


# -- stage 1: data -----------------------------------------------------------------------------


def summarize_frames(name: str, frames: list) -> dict:
    """Counts and ranges of a list of Frames (for the data summary)."""
    people = [p for f in frames for p in f.people]
    n_joints = len(people) * 15
    vis = sum(int(p.visible.sum()) for p in people)
    depths = [float(p.joints3d[:, 2].mean()) for p in people]
    valid_px = [float((f.depth > 0).mean()) for f in frames]
    return {
        "name": name,
        "frames": len(frames),
        "people": len(people),
        "people_per_frame": len(people) / max(len(frames), 1),
        "visible_joints_pct": 100.0 * vis / max(n_joints, 1),
        "person_depth_m": (min(depths), max(depths)) if depths else (0.0, 0.0),
        "valid_pixels_pct": 100.0 * float(np.mean(valid_px)) if valid_px else 0.0,
        "image": f"{frames[0].camera.width}x{frames[0].camera.height}" if frames else "-",
    }


def format_summary(rows: list[dict]) -> str:
    head = (
        "| set | frames | image | people | people/frame | visible joints % | "
        "person depth m | valid pixels % |\n|---|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {r['name']} | {r['frames']} | {r['image']} | {r['people']} | "
        f"{r['people_per_frame']:.2f} | {r['visible_joints_pct']:.1f} | "
        f"{r['person_depth_m'][0]:.2f}-{r['person_depth_m'][1]:.2f} | "
        f"{r['valid_pixels_pct']:.1f} |\n"
        for r in rows
    )
    return head + body


# -- stage 2: 2D --------------------------------------------------------------------------------


def table1(
    detector_path: Path | None, test_frames: dict[str, list], repeats: int
) -> tuple[str, dict]:
    """Table 1 analogue: params and CPU FPS per CNN; F-score of the detector per setting."""

    det = Detector.from_checkpoint(detector_path)
    fscores = {s: float(evaluate_detector(det, fr).max_fscore) for s, fr in test_frames.items()}
    rows, numbers = [], {}
    for arch in ("mpm", "rpm", "hg"):
        model = build_model(arch, seed=0)
        fps = [cnn_fps(model, hw, repeats) for hw in CNN_SIZES]
        paper = PAPER_TABLE1[arch]
        f = {s: fscores[s] for s in fscores} if arch == det.model.arch else {}
        numbers[arch] = {"params": count_parameters(model), "fps": fps, "fscore": f}
        fcells = " | ".join(f"{f[s]:.3f}" if s in f else "-" for s in test_frames)
        rows.append(
            f"| {paper['name']} | {count_parameters(model) / 1e6:.3f} M | {paper['params']} | "
            f"{fps[0]:.1f} | {fps[1]:.1f} | {paper['fps']} | {fcells} |"
        )
    head = (
        f"CPU, torch {torch.__version__}, {torch.get_num_threads()} thread(s), batch 1, "
        f"the CNN alone. F-score: the maximum 2D F-score of `{det.meta['path']}` "
        "(the other CNNs: see `rpose bench pose2d`).\n\n"
        "| CNN | params | params (paper) | FPS 320x240 | FPS 512x424 | FPS (paper, GTX 1050) | "
        + " | ".join(f"F-score {s}" for s in test_frames)
        + " |\n|---|---|---|---|---|---|"
        + "---|" * len(test_frames)
        + "\n"
    )
    return head + "\n".join(rows) + "\n", numbers


def train_2d_detector(
    out: Path, minutes: float, seed: int, smoke: bool, device: str = "cpu"
) -> Path:
    """Train an MPM on synthetic frames of both presets (what ``rpose train2d`` does)."""
    path = out / "pose2d" / "mpm_reproduce.pt"
    n = (40, 40) if smoke else (3000, 3000)
    cfg = TrainConfig(
        arch="mpm",
        epochs=1 if smoke else 20,
        max_minutes=minutes,
        seed=seed,
        steps_per_epoch=3 if smoke else None,
    )
    train_detector(cfg, path, synth=f"itop:{n[0]},panoptic:{n[1]}", device=device)
    return path


# -- stage 3: 3D --------------------------------------------------------------------------------


def _real_sets(setting: str, args: StudyOptions, source: Any) -> tuple[Any, dict, dict, dict]:
    """Prior and lifted sets (train, val, test) from the real dataset of ``setting``."""

    limit = args.max_real_frames
    if setting == "itop":
        train = ITOPDataset.from_folder(args.itop, split="train", view="side")
        test = ITOPDataset.from_folder(args.itop, split="test", view="side")
        prior = LimbPrior.fit(train.joints3d(), train.valid())
    else:
        dirs = args.panoptic.split(",")
        train = PanopticKinectSequence(dirs[0])
        test = PanopticKinectSequence(dirs[-1])
        sample = [train[i] for i in range(0, len(train), max(1, len(train) // 2000))]
        poses = np.concatenate([f.joints3d() for f in sample])
        prior = LimbPrior.fit(poses, np.concatenate([f.valid() for f in sample]))

    def lifted(ds, idx) -> dict:
        out: dict[str, list] = {"prior": [], "dummy": []}
        for s in range(0, len(idx), 200):
            frames = [ds[int(i)] for i in idx[s : s + 200]]
            kps = source(frames)
            for mode in out:
                out[mode].append(
                    build_lifted_set(
                        frames,
                        source,
                        prior,
                        mode,
                        keypoints=kps,
                        lift_options=LiftOptions(),
                    )
                )
        return {m: LiftedSet.concatenate(v) for m, v in out.items()}

    n_tr = len(train) if limit is None else min(limit, len(train))
    n_te = len(test) if limit is None else min(limit, len(test))
    rng = np.random.default_rng(args.seed)
    order = rng.permutation(n_tr)
    n_val = max(1, n_tr // 10)
    return (
        prior,
        lifted(train, order[n_val:]),
        lifted(train, order[:n_val]),
        lifted(test, np.arange(n_te)),
    )


def run_setting(setting: str, args: StudyOptions, source: Any, out: Path) -> dict:
    """Pairs, four trained variants and the Table 2 analogue of one setting."""

    smoke = args.smoke or is_smoke()
    base = with_overrides(PAPER if args.paper else COMPACT, seed=args.seed)
    if smoke:
        base = with_overrides(base, epochs=2, width=64, lr_halve_every=1, setting="smoke")
    real = (setting == "itop" and args.itop) or (setting == "panoptic" and args.panoptic)
    t0 = time.perf_counter()
    if real:
        prior, tr, va, te = _real_sets(setting, args, source)
        exp = Experiment(
            prior=prior,
            source=source.name,
            train=tr,
            val=va,
            test=te,
            lift_options=LiftOptions().as_kwargs(),
        )
        data = f"real {setting} data"
    else:
        n_train, n_val, n_test = args.frames or (SMOKE_FRAMES if smoke else DEFAULT_FRAMES)[setting]
        exp = prepare_synth_experiment(
            setting, n_train, n_val, n_test, args.seed, source, out / "pairs"
        )
        seeds = "/".join(str(args.seed + SPLIT_SEEDS[k]) for k in ("train", "val", "test"))
        data = (
            f"synthetic {setting}: {n_train} train / {n_val} val / {n_test} test frames "
            f"(seeds {seeds})"
        )
    t_pairs = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = train_variants(
        exp,
        tuple(VARIANTS),
        base,
        out / "regressor" / setting,
        resume=True,
        trained_on={"setting": setting, "seed": args.seed, "data": data},
        device=args.device,
    )
    t_train = time.perf_counter() - t0
    models = {v: m for v, (m, _) in res.items()}
    tables = variant_tables(models, exp.test)
    _, report = evaluate_lifted_set(exp.test["prior"])
    md = (
        f"Test set: {data}. 2D source: {exp.source}. Regressors: {base.setting} setting "
        f"(width {base.width}, {base.num_blocks} blocks, {base.epochs} epochs). "
        f"Lifting: {LiftOptions.from_record(exp.lift_options).describe()}. "
        f"People: {report.summary()}.\n\n"
        + tables_to_markdown(tables, "ap")
        + "\n"
        + tables_to_markdown(tables, "mpjpe")
    )
    shipped = shipped_tables(setting, exp)
    if shipped is not None:
        md += (
            f"\nThe shipped regressors on the same test people ({shipped['note']}):\n\n"
            + tables_to_markdown(shipped["tables"], "ap")
        )
    return {
        "markdown": md,
        "tables": tables,
        "shipped": shipped,
        "models": models,
        "prior": exp.prior,
        "history": {v: h for v, (_, h) in res.items()},
        "report": report,
        "timings": {"pairs": t_pairs, "train": t_train},
        "data": data,
        "setting_name": base.setting,
    }


def shipped_tables(setting: str, exp: Any) -> dict | None:
    """The Table 2 analogue of the shipped regressors ``data/regressor/<setting>_*.pt``.

    Evaluated on the experiment's own lifted test people, so it sits beside the table of
    the regressors trained in the run. ``None`` when no shipped file exists or when they
    were trained with other lifting options than ``exp`` uses (their inputs would differ).

    Returns:
        ``{"tables": label -> PartTable, "note": provenance text, "n_train_frames": ...}``.
    """

    models, infos = load_variants(SHIPPED_DIR, setting)
    if not models:
        return None
    try:
        trained_with = lift_options_of(infos)
    except ConfigError:  # the shipped variants disagree: no common input to score them on
        return None
    if trained_with != LiftOptions.from_record(exp.lift_options):
        return None
    frames = sorted({str(i.get("n_train_frames", "?")) for i in infos.values()})
    note = (
        f"`data/regressor/{setting}_*.pt`, trained on {'/'.join(frames)} synthetic frames; "
        "see data/README.md"
    )
    tables = variant_tables(models, exp.test)
    return {"tables": tables, "note": note, "n_train_frames": frames}


# -- figures ------------------------------------------------------------------------------------


# -- the whole study ----------------------------------------------------------------------------


def run_study(args: StudyOptions) -> int:
    """Run ``rpose reproduce``; returns the exit status."""

    smoke = args.smoke or is_smoke()
    torch.set_num_threads(2)
    out = Path(args.out)
    report_dir = out / "report"
    report_dir.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    results: dict[str, Any] = {"seed": args.seed, "smoke": smoke, "paper": args.paper}
    md: list[str] = [
        "# rposelib reproduction report\n",
        "Residual Pose (IROS 2020) reproduced on "
        + ("real data" if (args.itop or args.panoptic) else "synthetic depth people")
        + f" with `rpose reproduce` (seed {args.seed}"
        + (", smoke mode" if smoke else "")
        + "). Numbers are measured in this run.\n",
    ]
    t_all = time.perf_counter()

    def stage(name: str, t0: float) -> None:
        timings[name] = time.perf_counter() - t0
        print(f"    ({name}: {timings[name]:.1f} s)", flush=True)

    t0 = time.perf_counter()
    print("[1/7] data: the embedded synthetic datasets", flush=True)
    rows = [summarize_frames(n, load_tiny(n)) for n in TINY_SETS]
    table = format_summary(rows)
    print(table, flush=True)
    md.append("## Data (embedded tiny sets)\n\n" + table)
    results["data"] = rows
    stage("data", t0)

    t0 = time.perf_counter()
    print("[2/7] 2D: the detector and the Table 1 analogue", flush=True)
    det_path = Path(args.detector) if args.detector else None
    if args.train2d:
        det_path = train_2d_detector(out, args.train2d_minutes, args.seed, smoke, args.device)
    n2d = 10 if smoke else 150
    # the first frames of the 3D test stream (disjoint from every training seed)
    test2d = {s: generate(s, n2d, args.seed + SPLIT_SEEDS["test"]) for s in args.settings}
    t1, numbers = table1(det_path, test2d, repeats=1 if smoke else 5)
    print(t1, flush=True)
    md.append("## Table 1 analogue: 2D CNNs\n\n" + t1)
    results["table1"] = numbers
    stage("2d", t0)

    source = make_source("detector", det_path, seed=args.seed)
    trained: dict[str, dict] = {}
    for setting in args.settings:
        t0 = time.perf_counter()
        print(f"[3/7] 3D, {setting} setting: pairs, four regressors, Table 2 analogue", flush=True)
        r = run_setting(setting, args, source, out)
        trained[setting] = r
        print(r["markdown"], flush=True)
        title = "single person (ITOP-like)" if setting == "itop" else "multi-person (Panoptic-like)"
        fig = report_dir / f"table2_{setting}.png"

        plt.close(plot_parts(r["tables"], f"AP@10cm per body part, {title}", fig))
        md.append(f"## Table 2 analogue, {title}\n\n" + r["markdown"] + f"\n![]({fig.name})\n")
        results[f"table2_{setting}"] = {name: t.as_dict() for name, t in r["tables"].items()} | {
            "people": vars(r["report"]) | {"per_frame": None},
            "data": r["data"],
        }
        if r["shipped"] is not None:
            results[f"table2_{setting}_shipped"] = {
                name: t.as_dict() for name, t in r["shipped"]["tables"].items()
            } | {"note": r["shipped"]["note"]}
        results[f"timings_{setting}"] = r["timings"]
        stage(f"3d_{setting}", t0)

    if "panoptic" in trained:
        t0 = time.perf_counter()
        print("[4/7] cost per person: pipeline stages on frames with 1-8 people", flush=True)
        r = trained["panoptic"]
        pipe = Pipeline(
            Detector.from_checkpoint(det_path, device=args.device),
            r["prior"],
            r["models"]["rpose"],
            "rpose",
        )
        counts = (1, 2, 4, 8) if smoke else (1, 2, 3, 4, 5, 6, 7, 8)
        rows = cost_per_people(counts, frames_per_count=2 if smoke else 6, pipeline=pipe)
        cost = format_cost_table(rows)
        print(cost, flush=True)
        plot_cost(rows, report_dir / "cost_per_person.png")
        md.append(
            "## Cost against the number of people\n\nR-Pose pipeline (MPM, grouping, lifting "
            "and prior, regressor), CPU, batch 1, Kinect v2 frames.\n\n"
            + cost
            + "\n![](cost_per_person.png)\n"
        )
        results["cost_per_person"] = rows
        stage("cost_per_person", t0)

    status = 0
    t0 = time.perf_counter()
    real_dir = Path(args.real) if args.real else reference_dir()
    print(f"[5/7] real frames: the shipped models on real sensors ({real_dir})", flush=True)
    real_md, real_res = real_frames_section(
        real_dir, report_dir, stride=20 if smoke else 2, detector=args.detector
    )
    if real_md:
        print(real_md, flush=True)
        md.append("## Real frames\n\n" + real_md)
        results["real_frames"] = real_res
    else:
        print(f"    no real frames in {real_dir}; see ../shared/real/README.md", flush=True)
        md.append(
            f"## Real frames\n\nNo real frames found in `{real_dir}` (pass `--real DIR`; "
            "the files and their sources are listed in `../shared/real/README.md`).\n"
        )
    stage("real_frames", t0)

    if not args.no_notebooks:
        t0 = time.perf_counter()
        mode = "default" if args.full_notebooks else "smoke"
        print(f"[6/7] notebooks ({mode} mode): executing into {out / 'notebooks'}", flush=True)
        res = execute_notebooks(out / "notebooks", smoke=not args.full_notebooks)
        nb_md = "| notebook | seconds | status |\n|---|---|---|\n" + "".join(
            f"| {n} | {s:.1f} | {st} |\n" for n, s, st in res
        )
        md.append(f"## Notebooks ({mode} mode, executed into `notebooks/`)\n\n" + nb_md)
        status = 1 if any(not st.startswith("ok") for _, _, st in res) else 0
        stage("notebooks", t0)

    print("[7/7] report", flush=True)
    timings["total"] = time.perf_counter() - t_all
    md.append(
        "## Timings\n\n| stage | seconds |\n|---|---|\n"
        + "".join(f"| {k} | {v:.1f} |\n" for k, v in timings.items())
    )
    results["timings_s"] = timings
    results["config"] = {k: v for k, v in vars(args).items() if k != "func"}
    (report_dir / "report.md").write_text("\n".join(md))
    (report_dir / "results.json").write_text(json.dumps(results, indent=2, default=_json))
    if not args.no_notebooks:  # the book's index links the report now that it exists
        write_index(out / "notebooks", NOTEBOOK_DIR, report_dir / "report.md")
    print(f"report written to {report_dir / 'report.md'} ({timings['total'] / 60:.1f} min)")
    return status


def _json(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)
