"""Training loop of the 3D regressors (Section III of the paper).

As the paper: Adam, mini-batches of 128, learning rate 1e-3 halved every 20
epochs, 200 epochs, smooth-L1 loss averaged over joints, inputs and targets
standardised per coordinate with training statistics (stored in the
checkpoint). Two named settings:

- :data:`PAPER`: width 2048 (12.8 M parameters), 200 epochs, halve every 20.
- :data:`COMPACT` (the CPU default): width 512 (0.84 M parameters), 40 epochs,
  learning rate halved every 8 epochs (the same five-fold-per-100-epochs decay,
  compressed), everything else as the paper. It trains one variant in a few
  minutes on a laptop CPU and is what ``data/regressor/`` ships.

Loss: ``mean over valid joints of sum_xyz smooth_l1(x̂ - x*)`` in standardised
units, quadratic below ``loss_beta = 0.05`` standard deviations (about 1-2 cm)
and linear above, so nearly L1; unlabelled target joints are masked out. The
paper does not give its beta. With ``beta = 1`` (a whole standard deviation) the
loss is squared error for all but the grossest errors and pulls uncertain joints
towards the mean: on the synthetic test streams R-Pose lost 1.6 mAP on ITOP-style
frames (85.0 against 86.6) and 4.8 on Panoptic-style frames (48.5 against 53.3).

Mirror augmentation (``TrainConfig.mirror``; the paper has none): at every step
each training pair is replaced, with probability 1/2, by its mirror image (camera
``x`` negated, left and right joints swapped), and the standardisation is fitted on
both images, so the statistics are mirror-symmetric.

Validation after each epoch (loss, MPJPE and AP@10cm of the matched pairs),
tqdm bars, checkpoint after each epoch (with optimiser, scheduler and RNG
states, so ``resume=True`` continues exactly), a seed, deterministic on CPU
for a fixed thread count.

Distributed training (``torchrun``, :mod:`rposelib.distributed`): with ``W > 1``
processes every rank holds all the pairs and the same shuffled order; a step takes
a global batch of ``W · batch_size`` consecutive pairs of it (rank ``r`` the
``r``-th block, wrapping round at the end of the epoch), the mirror coin flips are
drawn for the global batch, the network is wrapped in DistributedDataParallel with
synchronised batch norm, and the loss is normalised by the global batch's count of
valid joints; so a step of ``W`` ranks × ``b`` pairs equals a step of one process
with ``W · b`` pairs (with ``dropout = 0``: dropout masks are drawn per rank, from
``(seed, epoch, rank)``). Only rank 0 shows progress and writes checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from rposelib import distributed
from rposelib.checkpoints import load_checkpoint, save_checkpoint, storage_flags, store_weights
from rposelib.errors import CheckpointError, ConfigError, ShapeError, describe_array
from rposelib.metrics import evaluate_frames
from rposelib.pose3d.regressor import (
    VARIANT_LABELS,
    VARIANTS,
    PoseRegressor,
    RegressorConfig,
    Standardizer,
    fit_standardizer,
    load_regressor,
    save_regressor,
)
from rposelib.skeleton import FLIP_PERM

__all__ = [
    "TrainConfig",
    "PAPER",
    "COMPACT",
    "SETTINGS",
    "PairData",
    "train_regressor",
    "regression_loss",
    "strip_training_state",
    "ship_bits",
    "with_overrides",
    "predict_lifted_set",
    "evaluate_lifted_set",
    "variant_tables",
    "train_variants",
    "matched_errors",
]


@dataclass
class TrainConfig:
    """Hyper-parameters of a training run.

    Attributes:
        variant: regressor variant (:data:`rposelib.pose3d.regressor.VARIANTS`).
        width, num_blocks, dropout: the network (see :class:`RegressorConfig`).
        epochs: passes over the training pairs.
        batch_size: mini-batch size (paper: 128).
        lr: initial Adam learning rate (paper: 1e-3).
        lr_halve_every: epochs between halvings of the learning rate (paper: 20).
        weight_decay: Adam weight decay (paper: none).
        seed: initial weights, dropout and shuffling.
        setting: name of the preset this config came from.
        loss_beta: where the smooth-L1 loss turns from quadratic to linear, in
            standardised units (one training standard deviation per coordinate).
        mirror: mirror augmentation (the paper has none): each training pair is
            replaced, with probability 1/2 per step, by its mirror image about the
            camera's y-z plane (:meth:`PairData.mirrored`), and the standardisation
            is fitted on both.
    """

    variant: str = "rpose"
    width: int = 512
    num_blocks: int = 3
    dropout: float = 0.25
    epochs: int = 40
    batch_size: int = 128
    lr: float = 1e-3
    lr_halve_every: int = 8
    weight_decay: float = 0.0
    seed: int = 0
    setting: str = "compact"
    loss_beta: float = 0.05
    mirror: bool = False

    def __post_init__(self) -> None:
        if self.variant not in VARIANTS:
            raise ConfigError(f"unknown variant {self.variant!r}; expected one of {list(VARIANTS)}")
        if self.epochs < 1 or self.batch_size < 2 or self.lr_halve_every < 1:
            raise ConfigError(
                f"epochs >= 1, batch_size >= 2 and lr_halve_every >= 1 required, got "
                f"{self.epochs}, {self.batch_size}, {self.lr_halve_every}"
            )

    def model_config(self) -> RegressorConfig:
        return RegressorConfig(self.variant, self.width, self.num_blocks, self.dropout)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


#: Values of fields that checkpoints written before the field existed were trained with.
_LEGACY_DEFAULTS: dict[str, Any] = {"loss_beta": 1.0, "mirror": False}


def _config_changes(saved: dict[str, Any], config: TrainConfig) -> dict[str, tuple[Any, Any]]:
    """Fields (but ``epochs``) where a checkpoint's saved training config differs from
    ``config``: name -> (saved, requested); a field the checkpoint lacks has its legacy value."""
    out = {}
    for k, v in config.to_dict().items():
        old = saved.get(k, _LEGACY_DEFAULTS.get(k))
        if k != "epochs" and old != v:
            out[k] = (old, v)
    return out


#: The paper's setting.
PAPER = TrainConfig(width=2048, epochs=200, lr_halve_every=20, setting="paper")
#: The compact CPU default (see the module docstring).
COMPACT = TrainConfig(width=512, epochs=40, lr_halve_every=8, setting="compact")
SETTINGS: dict[str, TrainConfig] = {"paper": PAPER, "compact": COMPACT}


@dataclass
class PairData:
    """Arrays of one split.

    Attributes:
        lifted: (N, J, 3) float32 metres.
        conf: (N, J) float32 in [0, 1].
        target: (N, J, 3) float32 metres.
        valid: (N, J) bool, labelled target joints.
    """

    lifted: np.ndarray
    conf: np.ndarray
    target: np.ndarray
    valid: np.ndarray

    def __post_init__(self) -> None:
        self.lifted = np.asarray(self.lifted, np.float32)
        self.target = np.asarray(self.target, np.float32)
        n, J = self.lifted.shape[:2] if self.lifted.ndim == 3 else (-1, -1)
        if (
            self.lifted.ndim != 3
            or self.lifted.shape[2] != 3
            or self.target.shape != self.lifted.shape
        ):
            raise ShapeError(
                f"lifted {describe_array(self.lifted)} and target {describe_array(self.target)} "
                "must both be (N, J, 3) metres"
            )
        self.conf = np.asarray(self.conf, np.float32)
        self.valid = np.asarray(self.valid, bool)
        if self.conf.shape != (n, J) or self.valid.shape != (n, J):
            raise ShapeError(
                f"conf {describe_array(self.conf)} and valid {describe_array(self.valid)} must be "
                f"({n}, {J})"
            )
        if not np.isfinite(self.lifted).all():
            raise ShapeError("lifted poses contain NaN/inf; the regressor needs filled poses")
        self.target = np.where(self.valid[..., None], self.target, 0.0).astype(np.float32)

    @classmethod
    def from_lifted_set(cls, ls: Any) -> PairData:
        """Matched pairs of a :class:`rposelib.pose3d.pairs.LiftedSet`."""
        return cls(*ls.pairs())

    def __len__(self) -> int:
        return int(self.lifted.shape[0])

    def mirrored(self) -> PairData:
        """The pairs seen in a mirror: camera ``x`` negated, left and right joints swapped.

        A mirrored scene is as plausible as the original one (the detector and the
        lifting treat left and right alike, up to the principal point's offset), so
        the mirror images are extra training pairs for free.
        """

        sign = np.array([-1.0, 1.0, 1.0], np.float32)
        return PairData(
            self.lifted[:, FLIP_PERM] * sign,
            self.conf[:, FLIP_PERM],
            self.target[:, FLIP_PERM] * sign,
            self.valid[:, FLIP_PERM],
        )

    @classmethod
    def concatenate(cls, parts: list[PairData]) -> PairData:
        """The pairs of several :class:`PairData` one after the other."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))

    def tensors(self, stats: Standardizer, channels: int) -> tuple[torch.Tensor, ...]:
        """Standardised network inputs (N, J, C), targets (N, J, 3) and valid (N, J)."""
        z = stats.standardize_input(self.lifted)
        if channels == 4:
            z = np.concatenate([z, self.conf[..., None]], axis=-1)
        y = stats.standardize_target(self.target)
        return (
            torch.from_numpy(z.astype(np.float32)),
            torch.from_numpy(y.astype(np.float32)),
            torch.from_numpy(self.valid),
        )


def regression_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    valid: torch.Tensor,
    beta: float = 1.0,
    num_valid: float | None = None,
) -> torch.Tensor:
    """Smooth-L1 over xyz, averaged over valid joints: (B, J, 3), (B, J, 3), (B, J) -> ().

    ``beta`` (standardised units) is where the loss turns from quadratic to linear.
    The readable version, written out with ``torch.where`` (``d**2 / (2 beta)`` below
    ``beta``, ``|d| - beta / 2`` above, summed over x, y, z, averaged over the labelled
    joints), is the "loss by hand" cell of notebook 04
    (``notebooks/04_residual_vs_coordinate_regression.ipynb``);
    ``tests/test_nb04_regressor_by_hand.py`` checks that both agree.
    ``num_valid`` replaces the batch's count of valid joints as the divisor (a
    distributed step divides every rank's sum by the global count over ``W``).
    """
    per_joint = F.smooth_l1_loss(pred, target, reduction="none", beta=beta).sum(-1)
    w = valid.to(per_joint.dtype)
    if num_valid is not None:
        return (per_joint * w).sum() / max(float(num_valid), 1e-12)
    return (per_joint * w).sum() / w.sum().clamp_min(1.0)


@torch.no_grad()
def _validate(
    model: PoseRegressor, z: torch.Tensor, y: torch.Tensor, v: torch.Tensor, stats: Standardizer
) -> dict[str, float]:
    model.eval()
    preds = torch.cat([model(z[s : s + 4096]) for s in range(0, len(z), 4096)])
    loss = float(regression_loss(preds, y, v))
    std = torch.as_tensor(stats.out_std).to(preds.device)
    err = torch.linalg.norm((preds - y) * std, dim=-1)  # metres
    vm = v.bool()
    mpjpe = float(err[vm].mean()) * 100.0 if vm.any() else math.nan
    ap = float((err[vm] <= 0.10).float().mean()) * 100.0 if vm.any() else math.nan
    return {"val_loss": loss, "val_mpjpe_cm": mpjpe, "val_ap10": ap}


def train_regressor(
    config: TrainConfig,
    train: PairData,
    val: PairData | None = None,
    checkpoint: str | os.PathLike | None = None,
    resume: bool = False,
    trained_on: dict[str, Any] | None = None,
    progress: bool = True,
    device: str | torch.device = "cpu",
    init: str | os.PathLike | None = None,
) -> tuple[PoseRegressor, list[dict[str, float]]]:
    """Train one regressor variant (from scratch, or fine-tuned from ``init``).

    Args:
        config: the hyper-parameters.
        train: training pairs.
        val: validation pairs (validated after every epoch when given).
        checkpoint: file written after every epoch (the last epoch's model; the
            training state rides in ``extra`` so that ``resume`` continues).
        resume: continue from ``checkpoint`` if it exists (its config must match).
        trained_on: provenance stored in the checkpoint.
        progress: tqdm bars.
        device: where to train (``"cpu"``, ``"cuda"``, ...); the returned model
            is on the CPU, and checkpoints are always written from CPU tensors.
        init: a regressor checkpoint of the same variant to fine-tune: its network
            and its standardisation are kept (the new pairs are expressed in the
            units the weights were trained in) and ``config``'s width, blocks and
            dropout are ignored; optimiser and schedule start afresh with ``config``.

    Returns:
        The trained model (eval mode) and the per-epoch history
        (``epoch, lr, train_loss, val_loss, val_mpjpe_cm, val_ap10, seconds``).
        Under ``torchrun`` every rank returns the same model and history.
    """
    where = distributed.ensure_group(device)
    world, rank = where.world_size, where.rank
    progress = progress and where.is_main
    if len(train) < 2:
        raise ShapeError(f"need at least 2 training pairs, got {len(train)}")
    mcfg = config.model_config()
    shared = mcfg.residual
    mirror = train.mirrored() if config.mirror else None
    fit_on = PairData.concatenate([train, mirror]) if mirror is not None else train
    stats = fit_standardizer(fit_on.lifted, fit_on.target, fit_on.valid, shared=shared)
    device = distributed.rank_device(device, where)
    torch.manual_seed(config.seed)
    model = PoseRegressor(mcfg, stats).to(device)
    ckpt_path = Path(checkpoint) if checkpoint is not None else None
    if init is not None and not (resume and ckpt_path is not None and ckpt_path.is_file()):
        model = load_regressor(init, variant=config.variant).to(device)
        mcfg = model.config
        stats = model.stats()
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=config.lr_halve_every, gamma=0.5)
    gen = torch.Generator().manual_seed(config.seed + 1)
    history: list[dict[str, float]] = []
    start_epoch = 0

    if resume and ckpt_path is not None and ckpt_path.is_file():
        model, ck = load_regressor(ckpt_path, return_checkpoint=True)
        extra = ck.get("extra") or {}
        saved = extra.get("train_config", {})
        mismatch = _config_changes(saved, config)
        if mismatch:
            raise CheckpointError(
                f"cannot resume from {ckpt_path}: its training config differs in {mismatch} "
                "(saved, requested)"
            )
        if "optimizer" not in extra:
            raise CheckpointError(f"cannot resume from {ckpt_path}: it holds no training state")
        model.to(device).train()
        mcfg = model.config
        stats = model.stats()
        opt = torch.optim.Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        opt.load_state_dict(extra["optimizer"])
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=config.lr_halve_every, gamma=0.5)
        sched.load_state_dict(extra["scheduler"])
        torch.set_rng_state(extra["torch_rng"])
        gen.set_state(extra["shuffle_rng"])
        history = [dict(h) for h in extra.get("history", [])]
        start_epoch = int(extra["epoch"])

    net = distributed.wrap_model(model, device)
    z, y, v = (t.to(device) for t in train.tensors(stats, mcfg.channels))
    if mirror is not None:
        zm, ym, vm = (t.to(device) for t in mirror.tensors(stats, mcfg.channels))
    vz = vy = vv = None
    if val is not None and len(val):
        vz, vy, vv = (t.to(device) for t in val.tensors(stats, mcfg.channels))
    n = len(z)
    bs = config.batch_size
    drop_last = n % bs == 1  # BatchNorm cannot train on a batch of one
    epochs = tqdm(
        range(start_epoch, config.epochs),
        desc=f"train {config.variant}",
        disable=not progress,
        initial=start_epoch,
        total=config.epochs,
    )
    for epoch in epochs:
        t0 = time.perf_counter()
        model.train()
        if where.active:  # dropout masks: one stream per rank and epoch, resumable
            torch.manual_seed(
                int(np.random.SeedSequence([config.seed, epoch, rank]).generate_state(1)[0])
            )
        perm = torch.randperm(n, generator=gen)
        tot, cnt = 0.0, 0
        if where.active:
            n_batches = math.ceil(n / (bs * world))
        else:
            n_batches = n // bs if drop_last else math.ceil(n / bs)
        for b in range(n_batches):
            num_valid = None
            if where.active:
                glob = perm[torch.from_numpy(distributed.global_positions(b, bs * world, 0, 1, n))]
                idx = glob[rank * bs : (rank + 1) * bs]
                # mirroring permutes joints, so the global count needs no flips
                num_valid = float(v[glob.to(v.device)].sum()) / world
            else:
                idx = perm[b * bs : (b + 1) * bs]
            if len(idx) < 2:
                continue
            idx = idx.to(z.device)
            zb, yb, vb = z[idx], y[idx], v[idx]
            if mirror is not None:
                coins = torch.rand(len(idx) * world, generator=gen) < 0.5
                flip = coins[rank * len(idx) : (rank + 1) * len(idx)].to(device)
                zb = torch.where(flip[:, None, None], zm[idx], zb)
                yb = torch.where(flip[:, None, None], ym[idx], yb)
                vb = torch.where(flip[:, None], vm[idx], vb)
            loss = regression_loss(net(zb), yb, vb, config.loss_beta, num_valid)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            tot += loss.item() * len(idx)
            cnt += len(idx)
        if where.active:  # the global batches' losses: the mean over ranks of theirs
            summed = distributed.all_reduce_sum(torch.tensor([tot], dtype=torch.float64))
            tot = float(summed[0]) / world
        lr = opt.param_groups[0]["lr"]
        sched.step()
        rec: dict[str, float] = {"epoch": epoch + 1, "lr": lr, "train_loss": tot / max(cnt, 1)}
        if vz is not None:
            rec.update(_validate(model, vz, vy, vv, stats))
        rec["seconds"] = time.perf_counter() - t0
        history.append(rec)
        epochs.set_postfix(
            {
                k: round(val_, 4)
                for k, val_ in rec.items()
                if k in ("train_loss", "val_mpjpe_cm", "val_ap10")
            }
        )
        if ckpt_path is not None and where.is_main:
            extra = {
                "history": history,
                "train_config": config.to_dict(),
                "epoch": epoch + 1,
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "shuffle_rng": gen.get_state(),
            }
            save_regressor(ckpt_path, model, trained_on=trained_on, extra=extra)
    if where.active:
        distributed.revert_sync_batchnorm(model)
        distributed.barrier()  # rank 0's last checkpoint is on disk before anyone returns
    model.to("cpu").eval()
    return model, history


def ship_bits(key: str) -> int:
    """Bits per weight of a shipped int8 regressor (``strip_training_state(int8=True)``).

    The hidden blocks (``blocks.*``, 93% of the weights) keep 7 bits: 127 levels per row,
    which LZMA packs into about 6.4 bits a weight. The first and last layers keep 8. Chosen
    on 2026-12-24 with ``python -m rposelib.benchmarks.regressor --shipped-accuracy 300``:
    7-bit blocks moved the twelve shipped regressors' float32 mAP@10cm by -0.13 to +0.02
    against 8 bits (6 bits in every layer: up to -0.58; 4 bits: up to -12.1) and shrink each
    file by about 100 kB, which keeps ``data/`` within 10 MB (issue 15; ``data/README.md``).
    """
    return 7 if key.startswith("blocks.") else 8


def strip_training_state(
    src: str | os.PathLike, dst: str | os.PathLike, half: bool = False, int8: bool = False
) -> Path:
    """Copy a regressor checkpoint without optimiser state (for shipping).

    Args:
        src: a checkpoint written by :func:`train_regressor` (or a slim copy).
        dst: where to write the slim copy.
        half: store the Linear weights as float16 (halves the size; loading casts back
            to float32).
        int8: store the Linear weights as int8 with one float32 scale per output row
            (:func:`~rposelib.checkpoints.quantize_rows`, LZMA-packed, 7 bits in the hidden
            blocks and 8 in the first and last layers, :func:`ship_bits`; about a fifth of
            the float32 size, the rounding error at most half a step of each row's largest
            weight; loading dequantises). Takes precedence over ``half``.
    """

    ck = load_checkpoint(src, kind="regressor")
    extra = dict(ck.get("extra") or {})
    for k in ("optimizer", "scheduler", "torch_rng", "shuffle_rng"):
        extra.pop(k, None)
    sd = ck["state_dict"]
    if int8 or half:
        precision = "int8" if int8 else "float16"
        where = f"{src} [state_dict]"
        sd = store_weights(sd, precision, where, bits=ship_bits)  # the Linear weights
    extra = storage_flags(extra, sd)  # what the file holds, whatever the source held
    return save_checkpoint(
        dst,
        ck["model"],
        ck["config"],
        sd,
        stats=ck["stats"],
        trained_on=ck["trained_on"],
        extra=extra,
        kind="regressor",
    )


def with_overrides(base: TrainConfig, **kw: Any) -> TrainConfig:
    """``base`` with the non-None keyword arguments replaced."""
    return replace(base, **{k: v for k, v in kw.items() if v is not None})


# -- evaluation: the Table 2 analogue ---------------------------------------------------------


def predict_lifted_set(model: PoseRegressor, ls: Any) -> np.ndarray:
    """Refine every lifted person of a :class:`~rposelib.pose3d.pairs.LiftedSet`: (N, J, 3) m."""
    conf = ls.conf if model.config.channels == 4 else None
    return model.predict(ls.lifted, conf)


def evaluate_lifted_set(ls: Any, poses: np.ndarray | None = None, threshold: float = 0.10):
    """AP@threshold / MPJPE of poses aligned with ``ls.lifted`` (default: the lifted ones).

    Every ground-truth person counts: people the 2D source missed or lifting rejected
    are misses in AP (:func:`rposelib.metrics.evaluate_frames`).

    Returns:
        (PartTable, MultiPersonReport).
    """

    preds, gts, gvs = ls.per_frame(poses)
    return evaluate_frames(preds, gts, gvs, threshold=threshold)


def variant_tables(
    models: dict[str, PoseRegressor],
    sets: dict[str, Any],
    threshold: float = 0.10,
    baseline: bool = True,
) -> dict[str, Any]:
    """The Table 2 analogue: a PartTable per method.

    Args:
        models: variant -> trained model (any subset of :data:`VARIANTS`).
        sets: lifting mode (``"prior"``, ``"dummy"``) -> test LiftedSet; each variant
            is evaluated on the set of its lifting mode.
        threshold: AP distance, metres.
        baseline: add the "Lifted only" row (the prior-lifted poses, no regressor).

    Returns:
        label (``VARIANT_LABELS``) -> PartTable, in the paper's column order.
    """

    out: dict[str, Any] = {}
    if baseline and "prior" in sets:
        out[VARIANT_LABELS["lifted"]] = evaluate_lifted_set(sets["prior"], None, threshold)[0]
    for v in ("rpose", "rpose_conf", "rpose_noprior", "creg"):
        if v in models:
            ls = sets[VARIANTS[v]["lifting"]]
            out[VARIANT_LABELS[v]] = evaluate_lifted_set(
                ls, predict_lifted_set(models[v], ls), threshold
            )[0]
    return out


# -- the experiment: data, training of every variant -----------------------------------------


def train_variants(
    experiment: Any,
    variants: tuple[str, ...] = tuple(VARIANTS),
    base: TrainConfig = COMPACT,
    out_dir: str | os.PathLike | None = None,
    resume: bool = True,
    progress: bool = True,
    trained_on: dict[str, Any] | None = None,
    device: str = "cpu",
) -> dict[str, tuple[PoseRegressor, list[dict[str, float]]]]:
    """Train each variant on its lifting mode's pairs; checkpoints ``<setting>-<variant>.pt``.

    ``device`` is where the networks train (see :func:`train_regressor`).

    Returns:
        variant -> (model, history).
    """

    out: dict[str, tuple[PoseRegressor, list[dict[str, float]]]] = {}
    for v in variants:
        cfg = replace(base, variant=v)
        ck = Path(out_dir) / f"{cfg.setting}-{v}.pt" if out_dir is not None else None
        mode = VARIANTS[v]["lifting"]
        data_key = json.dumps(
            experiment.train[mode].info.get("key", {}), sort_keys=True, default=str
        )
        prov = {
            "source": experiment.source,
            "lifting": mode,
            "lift_options": dict(experiment.lift_options),
            "n_train_pairs": len(experiment.pairs("train", v)),
            "data_key": hashlib.sha256(data_key.encode()).hexdigest()[:16],
            **(trained_on or {}),
        }
        res = resume
        if res and ck is not None and ck.is_file():
            old_ck = load_checkpoint(ck, kind="regressor")
            old = old_ck.get("trained_on") or {}
            saved = (old_ck.get("extra") or {}).get("train_config", {})
            changed = _config_changes(saved, cfg)
            if old.get("data_key") != prov["data_key"]:
                distributed.main_print(f"{ck}: trained on other pairs; training {v} from scratch")
                res = False
            elif changed:
                distributed.main_print(
                    f"{ck}: trained with other settings ({', '.join(changed)}); "
                    f"training {v} from scratch"
                )
                res = False
        out[v] = train_regressor(
            cfg,
            experiment.pairs("train", v),
            experiment.pairs("val", v),
            checkpoint=ck,
            resume=res,
            trained_on=prov,
            progress=progress,
            device=device,
        )
    return out


# -- analysis helpers (notebook 04) -----------------------------------------------------------


def matched_errors(ls: Any, poses: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint errors of the matched people: ``(M, J)`` metres and their ``(M, J)`` valid mask.

    Args:
        ls: a :class:`rposelib.pose3d.pairs.LiftedSet`.
        poses: (N, J, 3) predictions aligned with ``ls.lifted`` (default the lifted poses).
    """
    poses = ls.lifted if poses is None else np.asarray(poses)
    m = ls.match >= 0
    gt = ls.gt[ls.match[m]]
    return np.linalg.norm(poses[m] - gt, axis=-1), ls.gt_valid[ls.match[m]]
