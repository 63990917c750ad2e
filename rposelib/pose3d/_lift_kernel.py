"""The compiled lifting kernel: :func:`rposelib.pose3d.lifting.lift` in one loop (numba).

Imported only when ``numba`` is installed (the ``fast`` extra); :func:`lift` falls
back to its vectorised numpy path otherwise, or when ``RPOSE_NUMBA=0``.

Why a compiled loop: lifting one frame touches some sixty landmarks and a few
dozen window pixels, so the vectorised path's time is the fixed cost of its numpy
calls (about a hundred and fifty of them with the ``max_gap`` guard and the
window search, a microsecond or more each on a small CPU), more than the authors'
plain Python loop without hole filling. One compiled pass does the same steps
landmark by landmark in a few microseconds (``rpose bench lifting``).

Same floats as the vectorised path, to the last bit (the tests compare them):
the depth is read in its own dtype, person medians are ``0.5 * (a + b)`` of the
two middle readings in that dtype, the ``max_gap`` test rounds ``|z - median|``
to that dtype and compares it with ``max_gap`` in that dtype, a window's mean is
the float64 sum of its readings over their count (the sum of float32 depths of
metre scale is exact in float64 in any order) rounded to the depth's dtype, and
``x = Z (u - cx) / fx`` is evaluated in the keypoints' dtype. Every pixel read is
checked (NaN, inf or negative raise in the caller); the vectorised path also reads
pixel 0 of a frame for landmarks and window cells outside the image and checks it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: status codes of :func:`lift_kernel`
OK, BAD_DEPTH = 0, 1


@njit(cache=True, nogil=True)
def _median(row, n_pos, buf):  # pragma: no cover - compiled
    """Median of the positive values of ``row`` (insertion sort in ``buf``); 0 if none."""
    n = 0
    for j in range(row.shape[0]):
        x = row[j]
        if x > 0:
            k = n
            while k > 0 and buf[k - 1] > x:
                buf[k] = buf[k - 1]
                k -= 1
            buf[k] = x
            n += 1
    n_pos[0] = n
    if n == 0:
        return row.dtype.type(0)
    half = row.dtype.type(0.5)
    return half * (buf[(n - 1) // 2] + buf[n // 2])


@njit(cache=True, nogil=True)
def _bad(x):  # pragma: no cover - compiled
    return not (x >= 0 and x < np.inf)


@njit(cache=True, nogil=True)
def lift_kernel(
    uv,
    det,
    flat,
    base,
    H,
    W,
    window,
    max_window,
    wm_fx,
    max_gap,
    cam,
    points,
    zout,
    source,
    failed,
):  # pragma: no cover - compiled
    """Lift P people in place; returns :data:`OK` or :data:`BAD_DEPTH`.

    Args:
        uv: (P, J, 2) float pixels (read where ``det``).
        det: (P, J) bool, detected.
        flat: (N,) float depth, metres, the raveled frame(s).
        base: (P,) int64 offset of each person's frame in ``flat``.
        H, W: image size.
        window, max_window: pixels (as :func:`lift`).
        wm_fx: ``window_metres * fx`` (a float64), or a negative number for none.
        max_gap: metres in the depth's dtype, or a negative number for none.
        cam: (4,) ``cx, cy, fx, fy`` in ``uv``'s dtype.
        points: (P, J, 3) float32 out.
        zout: (P, J) depth-dtype out, the depth used (0 where none).
        source: (P, J) int8 out, depth source codes.
        failed: (P, J) bool out, detected without any depth.
    """
    P, J = det.shape
    zt = flat.dtype.type
    rmax = max_window // 2
    buf = np.empty(J, flat.dtype)
    n_pos = np.zeros(1, np.int64)
    ui = np.empty(J, np.int64)
    vi = np.empty(J, np.int64)
    use_gap = max_gap > 0
    lim = zt(max_gap)
    for p in range(P):
        b = base[p]
        z = zout[p]
        # direct readings (a landmark outside the image reads pixel 0, masked below)
        for j in range(J):
            source[p, j] = 0
            failed[p, j] = False
            ins = False
            ui[j] = 0
            vi[j] = 0
            if det[p, j]:
                ru = np.rint(uv[p, j, 0])
                rv = np.rint(uv[p, j, 1])
                # far outside: any big offset reads nothing (as int64 wrap-around does)
                ru = min(max(ru, -1e12), 1e12)
                rv = min(max(rv, -1e12), 1e12)
                ui[j] = np.int64(ru)
                vi[j] = np.int64(rv)
                ins = 0 <= ui[j] < W and 0 <= vi[j] < H
            x = flat[b + vi[j] * W + ui[j]] if ins else flat[b]
            if _bad(x):
                return BAD_DEPTH
            z[j] = x if ins else zt(0)
        med = _median(z, n_pos, buf)
        has = n_pos[0] > 0
        if use_gap and has:
            cut = False
            for j in range(J):
                if z[j] > 0 and abs(z[j] - med) > lim:
                    z[j] = zt(0)
                    cut = True
            if cut:
                med = _median(z, n_pos, buf)
                has = n_pos[0] > 0
        r0 = window // 2
        if wm_fx >= 0:
            side = zt(wm_fx) / max(med, zt(1e-6)) if has else zt(window)
            side = min(max(np.rint(side), zt(3)), zt(max_window))
            r0 = np.int64(side) // 2
        gap_on = use_gap and has
        left = 0
        for j in range(J):
            if z[j] > 0:
                source[p, j] = 1
                continue
            if not det[p, j]:
                continue
            # steps 1-2: windows of half-side r0, then doubled up to rmax
            r = r0
            step = 0
            while True:
                tot = 0.0
                n = 0
                for dv in range(-r, r + 1):
                    v = vi[j] + dv
                    vin = 0 <= v < H
                    for du in range(-r, r + 1):
                        u = ui[j] + du
                        if vin and 0 <= u < W:
                            x = flat[b + v * W + u]
                            if _bad(x):
                                return BAD_DEPTH
                            if x > 0 and (not gap_on or abs(x - med) <= lim):
                                tot += np.float64(x)
                                n += 1
                        elif _bad(flat[b]):
                            return BAD_DEPTH
                if n > 0:
                    z[j] = zt(tot / n)
                    source[p, j] = 2 if step == 0 else 3
                    break
                if r >= rmax:
                    failed[p, j] = True  # for now: step 3 below
                    left += 1
                    break
                step += 1
                r = min(max(r0, 1) * 2**step, rmax)
        if left:
            # step 3: the person's median over every depth it has after the windows
            med = _median(z, n_pos, buf)
            if n_pos[0] > 0:
                for j in range(J):
                    if failed[p, j]:
                        z[j] = med
                        source[p, j] = 4
                        failed[p, j] = False
        cx, cy, fx, fy = cam[0], cam[1], cam[2], cam[3]
        for j in range(J):
            zf = z[j] if (det[p, j] and not failed[p, j]) else zt(0)
            z[j] = zf
            points[p, j, 0] = zf * (uv[p, j, 0] - cx) / fx
            points[p, j, 1] = zf * (uv[p, j, 1] - cy) / fy
            points[p, j, 2] = zf
    return OK
