"""The 2D detector: depth frames in, people's 2D keypoints out (batched).

:class:`Detector` wraps a trained pose CNN (:mod:`rposelib.pose2d.models`) and
the grouping (:mod:`rposelib.pose2d.grouping`). It does not need the camera:
the CNN works on the depth image alone, at a fixed *input scale* (the full
frame is resized by ``input_scale`` with nearest-neighbour sampling, the way
the training canvases were made), and the keypoints come back in full-frame
pixels of the input.

Example::

    det = Detector.from_checkpoint("data/pose2d/mpm_synth.pt")   # backend="auto"
    keypoints = det(frame.depth)[0]        # (P, J, 3) u, v, score

Backends (:mod:`rposelib.pose2d.backends`): the CNN runs eagerly in PyTorch
(``"eager"``, the reference and :class:`Detector`'s default, since a model that is
still training changes its weights), in channels-last memory format, as a
frozen TorchScript trace (``"traced"``) or in ONNX Runtime (``"onnx"``, the
``onnx`` extra). :meth:`Detector.from_checkpoint` picks ``"auto"``: the fastest
one installed. All of them give the same maps within 1e-5.
"""

from __future__ import annotations

import itertools
import math
import numbers
import os
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import torch

from rposelib.checkpoints import dequantize_rows, load_checkpoint
from rposelib.config import DATA_DIR, torch_device
from rposelib.errors import (
    CheckpointError,
    ConfigError,
    ShapeError,
    ValueRangeError,
    describe_array,
)
from rposelib.pose2d.augment import scale_matrix
from rposelib.pose2d.backends import (
    BackendUnavailableError,
    CNNBackend,
    export_onnx,
    make_backend,
    onnxruntime_installed,
    resolve_backend,
)
from rposelib.pose2d.base import DEFAULT_INPUT_SCALE, PAD_VALUE
from rposelib.pose2d.grouping import GroupingParams, group
from rposelib.pose2d.models import PoseCNN, build_model, model_config, normalize_depth
from rposelib.skeleton import FLIP_PERM, LIMB_FLIP_PERM

__all__ = ["Detector", "resize_depth", "DEFAULT_CHECKPOINT"]

#: The pretrained MPM committed with the library (trained on synthetic data).
DEFAULT_CHECKPOINT = "pose2d/mpm_synth.pt"


#: Resize factors the detector accepts: a factor read from a damaged checkpoint
#: (``100`` makes a 320x240 frame a 32000x24000 input) is refused instead of allocated.
INPUT_SCALE_RANGE: tuple[float, float] = (0.05, 2.0)
#: Most frames per forward pass.
MAX_BATCH_SIZE = 1024


def _in_range(value: Any, lo: float, hi: float) -> bool:
    """Whether ``value`` is a real number (not a bool) in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    return math.isfinite(float(value)) and lo <= float(value) <= hi


def _short(value: Any) -> str:
    """``value`` for a message: its repr, cut to 80 characters, and its type."""
    text = repr(value)
    text = text if len(text) <= 80 else text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def resize_depth(depth: np.ndarray, scale: float) -> np.ndarray:
    """Nearest-neighbour resize of (H, W) depth by ``scale`` (pixel u -> scale * u).

    Returns:
        (round(H * scale), round(W * scale)) float32.
    """

    h, w = depth.shape
    if scale == 1.0:
        return np.asarray(depth, dtype=np.float32)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.warpAffine(
        np.asarray(depth, dtype=np.float32),
        scale_matrix(scale),
        size,
        flags=cv2.INTER_NEAREST,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0.0,
    )


class Detector:
    """Bottom-up multi-person 2D pose detector on depth images.

    Args:
        model: a pose CNN (:class:`rposelib.pose2d.models.PoseCNN`).
        input_scale: resize factor applied to the full frame before the CNN.
        params: grouping thresholds (:class:`GroupingParams`).
        batch_size: frames per forward pass.
        device: torch device.
        flip_test: also run the CNN on the mirrored frame and average the maps
            (mirrored back, left/right channels swapped with ``FLIP_PERM`` and
            ``LIMB_FLIP_PERM``, PAF x components negated); twice the CNN work
            (the other backends run both in one batch).
        backend: how to run the CNN: ``"eager"`` (the model's own forward),
            ``"channels_last"``, ``"traced"``, ``"onnx"`` or ``"auto"`` (the
            fastest installed); see :mod:`rposelib.pose2d.backends`. A backend other
            than eager snapshots the weights: call :meth:`set_backend` after
            changing them.
        threads: ONNX Runtime intra-op threads (None:
            :func:`rposelib.config.inference_threads`).
    """

    def __init__(
        self,
        model: PoseCNN,
        input_scale: float = DEFAULT_INPUT_SCALE,
        params: GroupingParams | None = None,
        batch_size: int = 8,
        device: str | torch.device = "cpu",
        flip_test: bool = False,
        backend: str = "eager",
        threads: int | None = None,
    ) -> None:
        if not isinstance(model, PoseCNN):
            raise ShapeError(f"Detector needs a PoseCNN, got {type(model).__name__}")
        if not _in_range(input_scale, *INPUT_SCALE_RANGE):
            lo, hi = INPUT_SCALE_RANGE
            raise ValueRangeError(
                f"input_scale must be a number in [{lo}, {hi}] (the resize factor of the frame "
                f"before the CNN), got {input_scale!r}"
            )
        if isinstance(batch_size, bool) or not isinstance(batch_size, int | np.integer):
            raise ValueRangeError(f"batch_size must be an integer >= 1, got {batch_size!r}")
        if not 1 <= batch_size <= MAX_BATCH_SIZE:
            raise ValueRangeError(
                f"batch_size must be in [1, {MAX_BATCH_SIZE}] frames, got {batch_size!r}"
            )
        if params is not None and not isinstance(params, GroupingParams):
            raise ConfigError(f"params must be GroupingParams, got {type(params).__name__}")
        device = torch_device(device) if isinstance(device, str) else device
        self.model = model.to(device).eval()
        self.input_scale = float(input_scale)
        self.params = params or GroupingParams()
        self.batch_size = int(batch_size)
        self.device = torch.device(device)
        self.flip_test = bool(flip_test)
        self.meta: dict[str, Any] = {}
        self.threads = threads
        self._backend: CNNBackend | None = None
        self.backend = "eager"
        self.set_backend(backend)

    @property
    def stride(self) -> int:
        return int(self.model.stride)

    def set_backend(self, backend: str = "auto") -> Detector:
        """Run the CNN through ``backend`` from now on (and rebuild it from the current weights).

        Args:
            backend: ``"auto"`` or one of :data:`rposelib.pose2d.backends.BACKENDS`.

        Returns:
            self; :attr:`backend` holds the resolved name.

        Raises:
            ConfigError: unknown name, or a CPU-only backend on a GPU.
            BackendUnavailableError: ``"onnx"`` without ONNX Runtime installed.
        """
        self.model.eval()
        self.backend = resolve_backend(backend, self.device)  # errors now, the build on first use
        self._backend = None
        return self

    def _runner(self) -> CNNBackend | None:
        """The built backend (None for eager), built from the current weights on first use."""
        if self._backend is None and self.backend != "eager":
            self._backend = make_backend(self.backend, self.model, self.device, self.threads)
        return self._backend

    @classmethod
    def from_checkpoint(
        cls, path: str | os.PathLike | None = None, backend: str = "auto", **overrides: Any
    ) -> Detector:
        """Load a detector saved by :func:`rposelib.pose2d.train.train` (kind ``"pose2d"``).

        Args:
            path: the checkpoint (default: the pretrained MPM in ``data/``).
            backend: how to run the CNN (default ``"auto"``: the fastest installed;
                see :mod:`rposelib.pose2d.backends`).
            **overrides: constructor arguments that replace the stored ones
                (``input_scale``, ``params``, ``batch_size``, ``device``,
                ``flip_test``, ``threads``).
        """

        path = DATA_DIR / DEFAULT_CHECKPOINT if path is None else path
        ckpt = load_checkpoint(path, kind="pose2d")
        cfg = dict(ckpt["config"])
        # other keys (the training settings, ...) are provenance, not needed to run
        mcfg = cfg.get("model")
        if not isinstance(mcfg, dict) or not isinstance(mcfg.get("arch"), str):
            raise CheckpointError(
                f"{path} [config][model]: is {_short(mcfg)}, expected a dict with 'arch' "
                "(a string) and the architecture's options"
            )
        scale = cfg.get("input_scale", DEFAULT_INPUT_SCALE)
        if not _in_range(scale, *INPUT_SCALE_RANGE):
            lo, hi = INPUT_SCALE_RANGE
            raise CheckpointError(
                f"{path} [config][input_scale]: is {_short(scale)}, expected a number in "
                f"[{lo}, {hi}] (the resize factor of the frame before the CNN)"
            )
        flip = cfg.get("flip_test", False)
        if not isinstance(flip, bool):
            raise CheckpointError(
                f"{path} [config][flip_test]: is {_short(flip)}, expected True or False"
            )
        try:
            gp = GroupingParams.from_dict(cfg.get("grouping", {}), f"{path} [config][grouping]")
        except ConfigError as exc:
            raise CheckpointError(str(exc)) from None
        mcfg = dict(mcfg)
        arch = mcfg.pop("arch")
        try:
            model = build_model(arch, **{str(k): v for k, v in mcfg.items()})
        except ConfigError as exc:
            raise CheckpointError(f"{path} [config][model]: {exc}") from None
        try:
            model.load_state_dict(dequantize_rows(ckpt["state_dict"], f"{path} [state_dict]"))
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0][:300]
            raise CheckpointError(
                f"{path}: the weights do not fit the {arch!r} model its config describes ({first})"
            ) from None
        kwargs: dict[str, Any] = {
            # checkpoints written before the factor was recorded were trained at the default
            "input_scale": float(scale),
            "params": gp,
            "flip_test": flip,
        }
        kwargs.update(overrides)
        det = cls(model, backend=backend, **kwargs)
        det.meta = {
            "path": str(path),
            "trained_on": ckpt.get("trained_on"),
            "extra": {k: v for k, v in (ckpt.get("extra") or {}).items() if k != "optimizer"},
        }
        return det

    def export_onnx(self, path: str | os.PathLike) -> dict[str, Any]:
        """Write the CNN's final stage as an ONNX graph (dynamic batch, height and width).

        The graph's contract is :func:`rposelib.pose2d.backends.export_onnx`'s; the
        detector's input scale, flip test and grouping thresholds are recorded in
        its metadata. Where ONNX Runtime is installed, the file is run once on a
        synthetic input of each sensor's resized size and compared with the eager
        model.

        Args:
            path: the ``.onnx`` file to write.

        Returns:
            ``{"path", "bytes", "max_abs_diff"}`` (the largest difference of the
            heatmaps and PAFs from eager, None without ONNX Runtime).

        Raises:
            BackendUnavailableError: when the exporter's packages are missing.
        """
        meta = {"input_scale": self.input_scale, "flip_test": self.flip_test}
        meta["grouping"] = self.params.to_dict()
        try:
            data = export_onnx(self.model, path, metadata=meta)
        except ImportError as exc:
            raise BackendUnavailableError(
                f"exporting to ONNX needs the onnx packages ({exc}); "
                "install them with pip install 'rposelib[onnx]'"
            ) from None
        diff = None
        if onnxruntime_installed():
            probe = Detector(self.model, self.input_scale, self.params, self.batch_size)
            probe.flip_test, probe.threads = self.flip_test, self.threads
            probe.set_backend("onnx")
            rng = np.random.default_rng(0)
            diff = 0.0
            for hw in ((240, 320), (424, 512)):
                x = rng.uniform(0.5, 4.0, (1, *hw)).astype(np.float32)
                for a, b in zip(probe.predict_maps(x), self._eager_maps(x), strict=True):
                    diff = max(diff, float(np.abs(a - b).max()))
        return {"path": str(path), "bytes": len(data), "max_abs_diff": diff}

    def _eager_maps(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict_maps` through the eager model whatever :attr:`backend` is."""
        saved = self.backend, self._backend
        self.backend, self._backend = "eager", None
        try:
            return self.predict_maps(depth)
        finally:
            self.backend, self._backend = saved

    def config(self) -> dict[str, Any]:
        """What a checkpoint stores to rebuild this detector."""
        return {
            "model": model_config(self.model),
            "input_scale": self.input_scale,
            "grouping": self.params.to_dict(),
            "flip_test": self.flip_test,
        }

    def _as_batch(self, depth: np.ndarray | Sequence[np.ndarray]) -> tuple[np.ndarray, bool]:
        if isinstance(depth, (list, tuple)):
            depth = np.stack([np.asarray(d) for d in depth])
        depth = np.asarray(depth)
        single = depth.ndim == 2
        if single:
            depth = depth[None]
        if depth.ndim != 3:
            raise ShapeError(
                f"Detector input has {describe_array(depth)}, expected (H, W) or (B, H, W) "
                "float32 metres"
            )
        if not np.issubdtype(depth.dtype, np.floating):
            raise ShapeError(
                f"Detector input has dtype {depth.dtype}, expected float32 metres "
                "(convert millimetres with rposelib.datasets.files)"
            )
        return depth, single

    @torch.no_grad()
    def predict_maps(self, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Final-stage confidence maps and PAFs.

        Args:
            depth: (B, H, W) float32 metres.

        Returns:
            ``heatmaps (B, J+1, h, w) float32`` and ``pafs (B, 2L, h, w) float32``
            on the grid of the resized input (stride ``self.stride``).
        """
        depth, _ = self._as_batch(depth)
        small = np.stack([resize_depth(d, self.input_scale) for d in depth])
        heats, pafs = [], []
        s = self.stride
        w = small.shape[2]
        if self.flip_test and w % s:
            small = np.pad(small, ((0, 0), (0, 0), (0, s - w % s)))  # zeros: no reading
        if self._runner() is not None:
            return self._predict_backend(small, (w + s - 1) // s)
        for i in range(0, len(small), self.batch_size):
            x = torch.from_numpy(normalize_depth(small[i : i + self.batch_size]))[:, None]
            hm, pf = self.model(x.to(self.device))[-1]
            if self.flip_test:
                hf, pff = self.model(torch.flip(x, dims=[-1]).to(self.device))[-1]
                hf = torch.flip(hf, dims=[-1])
                pff = torch.flip(pff, dims=[-1])
                perm = np.r_[FLIP_PERM, len(FLIP_PERM)]  # background stays last
                hm = 0.5 * (hm + hf[:, perm])
                lp = np.stack([2 * LIMB_FLIP_PERM, 2 * LIMB_FLIP_PERM + 1], axis=1).ravel()
                pff = pff[:, lp]
                pff[:, 0::2] = -pff[:, 0::2]
                pf = 0.5 * (pf + pff)
            gw = (w + s - 1) // s
            heats.append(hm[..., :gw].float().cpu().numpy())
            pafs.append(pf[..., :gw].float().cpu().numpy())
        return np.concatenate(heats), np.concatenate(pafs)

    def _predict_backend(self, small: np.ndarray, gw: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict_maps` through :attr:`_backend`: the same maps as the eager loop.

        ``small``: (B, h, w) resized depth (width already padded for the flip test);
        ``gw``: grid columns to keep. The frame and its mirror run as one batch,
        both padded right and bottom like ``PoseCNN.forward`` pads them.
        """
        assert self._backend is not None
        m = int(self.model.input_multiple)
        _, h, w = small.shape
        gh, gw_all = self.model.output_shape(h, w)
        pad = ((0, 0), (0, 0), (0, (-h) % m), (0, (-w) % m))
        perm = np.r_[FLIP_PERM, len(FLIP_PERM)]  # background stays last
        lp = np.stack([2 * LIMB_FLIP_PERM, 2 * LIMB_FLIP_PERM + 1], axis=1).ravel()
        heats, pafs = [], []
        for i in range(0, len(small), self.batch_size):
            x = normalize_depth(small[i : i + self.batch_size])[:, None]
            n = len(x)
            if self.flip_test:
                x = np.concatenate([x, x[..., ::-1]])
            hm, pf = self._backend(np.pad(x, pad, constant_values=PAD_VALUE))
            hm, pf = hm[..., :gh, :gw_all], pf[..., :gh, :gw_all]
            if self.flip_test:
                hf, pff = hm[n:, perm, :, ::-1], pf[n:][:, lp, :, ::-1]
                pff[:, 0::2] = -pff[:, 0::2]
                hm = 0.5 * (hm[:n] + hf)
                pf = 0.5 * (pf[:n] + pff)
            heats.append(np.ascontiguousarray(hm[..., :gw], dtype=np.float32))
            pafs.append(np.ascontiguousarray(pf[..., :gw], dtype=np.float32))
        return np.concatenate(heats), np.concatenate(pafs)

    def __call__(self, depth: np.ndarray | Sequence[np.ndarray]) -> list[np.ndarray]:
        """Detect people.

        Args:
            depth: (H, W) or (B, H, W) float32 metres (0 = no reading), or a
                list of (H, W) frames of one size.

        Returns:
            B arrays keypoints2d (P_i, J, 3) float32: u, v in full-frame pixels,
            score in [0, 1] (0 = joint not detected).
        """
        depth, _ = self._as_batch(depth)
        heat, pafs = self.predict_maps(depth)
        return [
            group(h, p, self.stride, self.input_scale, self.params)
            for h, p in zip(heat, pafs, strict=True)
        ]

    def joint_confidences(
        self, depth: np.ndarray, joints2d: Sequence[np.ndarray], radius: int = 1
    ) -> list[np.ndarray]:
        """The confidence map's peak at known joints: how sure the CNN is where people are.

        For each frame and each person, the maximum of joint ``j``'s final-stage
        confidence map over the grid cells within ``radius`` of the joint's cell
        (pixel ``(u, v)`` maps to cell ``(u, v) * input_scale / stride``).

        Args:
            depth: (B, H, W) float32 metres (or one (H, W) frame).
            joints2d: per frame, the people's (P, J, 2+) pixel positions (u, v
                first); non-finite positions give nan.
            radius: half-size of the window, grid cells.

        Returns:
            B arrays (P, J) float32 in [0, 1], nan where the joint is unknown or
            outside the image.
        """
        depth, _ = self._as_batch(depth)
        if len(joints2d) != len(depth):
            raise ShapeError(f"{len(joints2d)} joint sets for {len(depth)} depth frames")
        heat, _ = self.predict_maps(depth)
        out = []
        for hm, people in zip(heat, joints2d, strict=True):
            people = np.asarray(people, dtype=np.float64).reshape(
                -1, hm.shape[0] - 1, np.shape(people)[-1]
            )
            conf = np.full(people.shape[:2], np.nan, np.float32)
            cells = np.rint(people[..., :2] * self.input_scale / self.stride)
            for p, j in itertools.product(range(people.shape[0]), range(people.shape[1])):
                cu, cv = cells[p, j]
                if not (np.isfinite(cu) and np.isfinite(cv)):
                    continue
                cu, cv = int(cu), int(cv)
                if not (0 <= cu < hm.shape[2] and 0 <= cv < hm.shape[1]):
                    continue
                win = hm[
                    j, max(cv - radius, 0) : cv + radius + 1, max(cu - radius, 0) : cu + radius + 1
                ]
                conf[p, j] = float(win.max())
            out.append(conf)
        return out

    def detect_frames(self, frames: Sequence[Any]) -> list[np.ndarray]:
        """:meth:`__call__` over :class:`rposelib.frames.Frame` objects of any sizes."""
        out: list[np.ndarray] = []
        i = 0
        while i < len(frames):
            j = i
            shape = frames[i].depth.shape
            while j < len(frames) and frames[j].depth.shape == shape and j - i < self.batch_size:
                j += 1
            out.extend(self([f.depth for f in frames[i:j]]))
            i = j
        return out
