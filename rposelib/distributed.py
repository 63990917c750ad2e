"""Process-group helpers for training with ``torchrun`` (PyTorch's DistributedDataParallel).

The same command line trains in one process or in many::

    rpose train2d --synth itop:4000 --out build/mpm.pt
    torchrun --nproc_per_node 2 -m rposelib.cli train2d --synth itop:4000 --out build/mpm.pt

``torchrun`` announces the run through the environment variables ``RANK``,
``WORLD_SIZE`` and ``LOCAL_RANK`` (plus ``MASTER_ADDR`` / ``MASTER_PORT``);
:func:`env_info` reads them, and :func:`session` joins the process group
(NCCL when the training device is a CUDA GPU, gloo otherwise) when the world
has more than one process. Without them, or with ``WORLD_SIZE=1``, nothing is
initialised and the trainers behave exactly as before.

The trainers use PyTorch's engine throughout: :class:`torch.nn.parallel.
DistributedDataParallel` averages the gradients, and the batch-norm layers are
synchronised over the ranks (:func:`convert_sync_batchnorm`) so that one step of
``W`` ranks with ``b`` canvases each equals one step of one process with ``W·b``
canvases. On CUDA that is :class:`torch.nn.SyncBatchNorm`; PyTorch's layer refuses
CPU tensors, so on CPU (gloo) :class:`SyncBatchNorm` computes the same batch
statistics and gradients with its own forward and backward (one sum over the ranks
each).
"""

from __future__ import annotations

import atexit
import contextlib
import datetime
import os
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from rposelib.errors import ConfigError

__all__ = [
    "ENV_VARS",
    "DistInfo",
    "env_info",
    "info",
    "backend_for",
    "rank_device",
    "session",
    "ensure_group",
    "barrier",
    "broadcast_object",
    "all_gather_objects",
    "all_reduce_sum",
    "main_first",
    "main_print",
    "global_positions",
    "SyncBatchNorm",
    "convert_sync_batchnorm",
    "revert_sync_batchnorm",
    "wrap_model",
]

#: What ``torchrun`` sets in every process it starts.
ENV_VARS = ("RANK", "WORLD_SIZE", "LOCAL_RANK")

#: Minutes a collective waits for the other ranks (``RPOSE_DIST_TIMEOUT_MIN`` overrides):
#: rank 0 may prepare (and cache) the training data while the others wait.
DEFAULT_TIMEOUT_MIN = 120.0


@dataclass(frozen=True)
class DistInfo:
    """Where this process stands in a distributed run.

    Attributes:
        rank: global rank, 0 .. world_size - 1.
        world_size: number of processes (1 = not distributed).
        local_rank: rank on this machine (picks the GPU).
    """

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def active(self) -> bool:
        """More than one process takes part."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the one that logs, shows progress and writes files."""
        return self.rank == 0


def _env_int(name: str, default: int) -> int:
    text = os.environ.get(name)
    if text is None or text == "":
        return default
    try:
        return int(text)
    except ValueError:
        raise ConfigError(
            f"environment variable {name}={text!r} is not an integer (torchrun sets {ENV_VARS})"
        ) from None


def env_info() -> DistInfo:
    """The run as ``torchrun`` announced it in the environment (one process when absent).

    Raises:
        ConfigError: the variables are not integers or are inconsistent.
    """
    world = _env_int("WORLD_SIZE", 1)
    rank = _env_int("RANK", 0)
    local = _env_int("LOCAL_RANK", rank)
    if world < 1 or not 0 <= rank < world or local < 0:
        raise ConfigError(
            f"inconsistent torchrun environment: RANK={rank}, WORLD_SIZE={world}, "
            f"LOCAL_RANK={local} (expected 0 <= RANK < WORLD_SIZE and LOCAL_RANK >= 0)"
        )
    return DistInfo(rank, world, local)


def info() -> DistInfo:
    """This process's place: from the initialised process group, else from the environment."""
    if dist.is_available() and dist.is_initialized():
        return DistInfo(dist.get_rank(), dist.get_world_size(), env_info().local_rank)
    return env_info()


def backend_for(device: torch.device | str) -> str:
    """``"nccl"`` for CUDA devices, ``"gloo"`` for everything else."""
    return "nccl" if torch.device(device).type == "cuda" else "gloo"


def rank_device(device: torch.device | str, where: DistInfo | None = None) -> torch.device:
    """The device of this rank: ``cuda`` without an index becomes ``cuda:LOCAL_RANK``."""
    dev = torch.device(device)
    where = where or info()
    if dev.type == "cuda" and dev.index is None and where.active:
        return torch.device("cuda", where.local_rank)
    return dev


def _timeout() -> datetime.timedelta:
    text = os.environ.get("RPOSE_DIST_TIMEOUT_MIN")
    try:
        minutes = float(text) if text else DEFAULT_TIMEOUT_MIN
    except ValueError:
        raise ConfigError(f"RPOSE_DIST_TIMEOUT_MIN={text!r} is not a number of minutes") from None
    return datetime.timedelta(minutes=minutes)


@contextlib.contextmanager
def session(device: torch.device | str = "cpu") -> Iterator[DistInfo]:
    """Join the process group for the body when ``torchrun`` started several processes.

    Does nothing in a single process or when the group is already initialised;
    otherwise initialises the default group (NCCL for a CUDA ``device``, gloo
    otherwise) and selects this rank's GPU. The group then lives until the process
    exits (it is destroyed at exit), so later sessions of the same process, e.g.
    one per regressor variant, reuse it: torchrun's rendezvous serves one group per
    process.

    Yields:
        This process's :class:`DistInfo`.
    """
    yield ensure_group(device)


def ensure_group(device: torch.device | str = "cpu") -> DistInfo:
    """Initialise the process group if ``torchrun`` asked for one and it is not yet up.

    What :func:`session` does, as a call: the trainers use it so that calling them
    directly from a script under ``torchrun`` works too.

    Returns:
        This process's :class:`DistInfo`.
    """
    where = env_info()
    if not where.active or (dist.is_available() and dist.is_initialized()):
        return info()
    if not dist.is_available():
        raise ConfigError("WORLD_SIZE > 1 but this torch build has no torch.distributed")
    dev = rank_device(device, where)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    dist.init_process_group(backend_for(dev), timeout=_timeout())
    atexit.register(_destroy)
    return info()


def _destroy() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def barrier() -> None:
    """Wait for every rank (no-op in one process)."""
    if info().active:
        dist.barrier()


def broadcast_object(obj: Any, src: int = 0) -> Any:
    """Rank ``src``'s (picklable) ``obj`` on every rank (``obj`` itself in one process)."""
    if not info().active:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=src)
    return box[0]


def all_gather_objects(obj: Any) -> list[Any]:
    """Every rank's (picklable) ``obj``, in rank order (``[obj]`` in one process)."""
    where = info()
    if not where.active:
        return [obj]
    out: list[Any] = [None] * where.world_size
    dist.all_gather_object(out, obj)
    return out


def all_reduce_sum(values: torch.Tensor) -> torch.Tensor:
    """The element-wise sum of ``values`` over the ranks (a new tensor; a copy in one process)."""
    out = values.detach().clone()
    if info().active:
        dist.all_reduce(out)
    return out


@contextlib.contextmanager
def main_first() -> Iterator[None]:
    """Rank 0 runs the body first, the others after it (e.g. rank 0 writes a cache they read)."""
    where = info()
    if where.active and not where.is_main:
        dist.barrier()
    yield
    if where.active and where.is_main:
        dist.barrier()


def main_print(*args: Any, **kwargs: Any) -> None:
    """``print`` on rank 0 only."""
    if info().is_main:
        print(*args, **kwargs)


def global_positions(step: int, batch: int, rank: int, world: int, n: int) -> np.ndarray:
    """Positions in an epoch's order of the samples rank ``rank`` takes at ``step``.

    The ``W`` ranks together take a global batch of ``W · batch`` consecutive
    positions, rank ``r`` the ``r``-th block of ``batch``; positions past the end
    wrap round to the start (as :class:`torch.utils.data.DistributedSampler` pads),
    so every rank's batch has exactly ``batch`` samples.

    Returns:
        ``(batch,)`` int64 positions in ``[0, n)``.
    """
    start = (step * world + rank) * batch
    return (start + np.arange(batch, dtype=np.int64)) % max(1, n)


class SyncBatchNorm(nn.modules.batchnorm._BatchNorm):
    """Batch norm synchronised over the ranks for CPU tensors (gloo).

    What :class:`torch.nn.SyncBatchNorm` does on GPUs (which refuses CPU tensors):
    in training mode with an initialised process group the batch statistics are
    the (biased) mean and variance of the union of every rank's batch, and the
    backward pass carries every rank's gradient through them
    (:class:`_SyncBatchNormFn`, about the cost of a plain batch norm); running
    statistics are updated with the unbiased variance, as
    :class:`torch.nn.BatchNorm2d` does. In eval mode and without a process group it
    is plain batch norm. Any input ``(B, C, ...)``.
    """

    def _check_input_dim(self, input: torch.Tensor) -> None:  # noqa: A002 (torch's name)
        if input.dim() < 2:
            raise ValueError(f"expected at least 2D input (got {input.dim()}D input)")

    def forward(self, input: torch.Tensor) -> torch.Tensor:  # noqa: A002 (torch's name)
        """Normalise ``input`` ``(B, C, ...)`` over the batch of every rank."""
        sync = self.training and dist.is_available() and dist.is_initialized()
        if not sync:
            return super().forward(input)
        self._check_input_dim(input)
        w = self.weight if self.affine else None
        b = self.bias if self.affine else None
        out, mean, var, n = _SyncBatchNormFn.apply(input, w, b, float(self.eps))
        if self.track_running_stats and self.running_mean is not None:
            with torch.no_grad():
                self.num_batches_tracked.add_(1)
                m = (
                    self.momentum
                    if self.momentum is not None
                    else 1.0 / float(self.num_batches_tracked)
                )
                unbiased = var * (n / (n - 1).clamp_min(1.0))
                self.running_mean.mul_(1.0 - m).add_(mean.to(input.dtype), alpha=m)
                self.running_var.mul_(1.0 - m).add_(unbiased.to(input.dtype), alpha=m)
        return out


def _sum_over_ranks(values: torch.Tensor) -> torch.Tensor:
    """The sum of a small tensor over the ranks, the same on every rank.

    An all-gather and a local sum in rank order: on gloo over loopback an all-gather
    of a few hundred numbers takes half the time of an all-reduce (about 1 ms against
    2 ms on the 2-core machine), and a step makes two of these per batch-norm layer.
    """
    world = dist.get_world_size()
    if world == 1:
        return values
    flat = values.reshape(-1).contiguous()
    out = torch.empty(world * flat.numel(), dtype=values.dtype, device=values.device)
    dist.all_gather_into_tensor(out, flat)  # gloo wants the output flat
    return out.view(world, -1).sum(0).view(values.shape)


class _SyncBatchNormFn(torch.autograd.Function):
    """Batch norm over the union of the ranks' batches, forward and backward by hand.

    Forward: each rank's mean and sum of squares about it (float32 sums: a float64
    reduction over a CPU activation costs ten times more), and one sum over the ranks
    (:func:`_sum_over_ranks`) of the count, count x mean and squares + count x mean^2
    in float64 give the union's mean and (biased) variance; ``y = (x - mean) /
    sqrt(var + eps) * w + b`` is one multiply-add on the locally centred input.
    Backward: the per-channel sums of ``dy`` and ``dy (x - mean)``, summed over the
    ranks (one call), give the textbook batch-norm input gradient of the union; the
    weight and bias gradients are the rank's own (DistributedDataParallel averages
    them). A few passes over the
    activation each way, where composing the layer from autograd's elementwise
    operations took some twenty-five.
    """

    @staticmethod
    def forward(ctx, x, weight, bias, eps):  # noqa: D102 (torch's API)
        c = x.shape[1]
        dims = [0, *range(2, x.dim())]
        shape = [1, c] + [1] * (x.dim() - 2)
        count = float(x.numel() // max(1, c))
        mean_l = x.sum(dims) / count
        centred = x - mean_l.view(shape)
        m64 = mean_l.double()
        sq_l = (centred * centred).sum(dims).double()
        n_l = torch.full((1,), count, dtype=torch.float64, device=x.device)
        stats = torch.cat([count * m64, sq_l + count * m64 * m64, n_l])
        stats = _sum_over_ranks(stats)
        n = stats[2 * c]
        mean = stats[:c] / n
        var = (stats[c : 2 * c] / n - mean * mean).clamp_min(0.0)
        invstd = torch.rsqrt(var + eps)
        delta = (m64 - mean).to(x.dtype)  # x - mean = centred + delta
        inv = invstd.to(x.dtype)
        scale = inv if weight is None else inv * weight
        shift = delta * scale if bias is None else delta * scale + bias
        out = torch.addcmul(shift.view(shape), centred, scale.view(shape))
        ctx.save_for_backward(centred, weight, delta, inv)
        ctx.n = float(n)
        ctx.has_bias = bias is not None
        ctx.mark_non_differentiable(mean, var, n)
        return out, mean, var, n

    @staticmethod
    def backward(ctx, dy, _mean, _var, _n):  # noqa: D102 (torch's API)
        centred, weight, delta, inv = ctx.saved_tensors
        c = centred.shape[1]
        dims = [0, *range(2, centred.dim())]
        shape = [1, c] + [1] * (centred.dim() - 2)
        dy = dy.contiguous()
        sum_dy = dy.sum(dims)
        sum_dy_xmu = (dy * centred).sum(dims) + delta * sum_dy  # sum dy (x - mean)
        grad_w = sum_dy_xmu * inv if weight is not None else None
        grad_b = sum_dy if ctx.has_bias else None
        total = torch.cat([sum_dy, sum_dy_xmu]).double()
        total = _sum_over_ranks(total)
        n = ctx.n
        inv64 = inv.double()
        a = total[:c] / n  # mean of dy over the union
        k2 = total[c:] * inv64 * inv64 / n  # mean of dy (x - mean) / (var + eps)
        k = inv if weight is None else inv * weight
        # dx = k (dy - a - (x - mean) k2), with x - mean = centred + delta
        const = (a + delta.double() * k2).to(dy.dtype)
        dx = torch.addcmul(dy, centred, -k2.to(dy.dtype).view(shape))
        dx.sub_(const.view(shape)).mul_(k.view(shape))
        return dx, grad_w, grad_b, None


def _swap_batchnorm(module: nn.Module, make: Any) -> nn.Module:
    """Replace every batch-norm child (recursively) by ``make(old)``, keeping the tensors."""
    for name, child in module.named_children():
        new = make(child)
        if new is not child:
            setattr(module, name, new)
        else:
            _swap_batchnorm(child, make)
    return module


def _moved(old: nn.modules.batchnorm._BatchNorm, cls: type) -> nn.Module:
    """A ``cls`` layer holding ``old``'s very parameters and buffers (so optimisers keep them)."""
    new = cls(old.num_features, old.eps, old.momentum, old.affine, old.track_running_stats)
    if old.affine:
        new.weight, new.bias = old.weight, old.bias
    new.running_mean = old.running_mean
    new.running_var = old.running_var
    new.num_batches_tracked = old.num_batches_tracked
    new.train(old.training)
    new._rpose_original = type(old)
    return new


def convert_sync_batchnorm(module: nn.Module, device: torch.device | str = "cpu") -> nn.Module:
    """Swap the batch-norm layers of ``module`` for synchronised ones, in place.

    :class:`torch.nn.SyncBatchNorm` on CUDA, :class:`SyncBatchNorm` elsewhere. The
    new layers hold the same parameter and buffer tensors (an optimiser built before
    keeps working, the state dict keeps its keys); :func:`revert_sync_batchnorm`
    swaps them back.
    """
    cls = nn.SyncBatchNorm if torch.device(device).type == "cuda" else SyncBatchNorm

    def make(m: nn.Module) -> nn.Module:
        synced = isinstance(m, (SyncBatchNorm, nn.SyncBatchNorm))
        if isinstance(m, nn.modules.batchnorm._BatchNorm) and not synced:
            return _moved(m, cls)
        return m

    if isinstance(module, nn.modules.batchnorm._BatchNorm):
        return make(module)
    return _swap_batchnorm(module, make)


def revert_sync_batchnorm(module: nn.Module) -> nn.Module:
    """Undo :func:`convert_sync_batchnorm` in place (the layers get their original classes)."""

    def make(m: nn.Module) -> nn.Module:
        if isinstance(m, (SyncBatchNorm, nn.SyncBatchNorm)) and hasattr(m, "_rpose_original"):
            return _moved(m, m._rpose_original)
        return m

    return _swap_batchnorm(module, make)


def wrap_model(model: nn.Module, device: torch.device, sync_bn: bool = True) -> nn.Module:
    """``model`` ready for a distributed step: synchronised batch norm inside DDP.

    In one process ``model`` itself is returned. Otherwise its batch-norm layers are
    converted in place (:func:`convert_sync_batchnorm`; not with ``sync_bn=False``,
    each rank then normalises over its own batch) and it is wrapped in
    :class:`~torch.nn.parallel.DistributedDataParallel` (``device_ids`` set on CUDA);
    the wrapper's ``.module`` is ``model``.
    """
    if not info().active:
        return model
    if sync_bn:
        convert_sync_batchnorm(model, device)
    ids = [device.index] if device.type == "cuda" and device.index is not None else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids)
