"""Seed 000 §III binary pixel tests, numba-compiled, and the two ways of placing their probes.

A test is (kind, u, v, t):
  kind 0  two-pixel depth test    f = d(u) - d(v)
  kind 1  three-pixel depth test  f = (d(u) - d(w)) - (d(w) - d(v)),  w = u + t (v - u), t in [0, 1]
  kind 2  one-pixel curvature     f = |H(u)|
and a node sends a sample left when f <= threshold.

A sample is an image index plus a *frame* (ref_row, ref_col, scale_row, scale_col): a probe at
offset o = (o_row, o_col) reads pixel floor(ref + o * scale). Two offset modes fill the frame:
  bbox   seed 000, whole-image tasks: ref = the cloth bounding box's top-left corner, scale = its
         height and width, offsets in [0, 1] (scale invariance). A negative column scale mirrors.
  pixel  Shotton et al., per-pixel tasks: ref = the pixel's centre, scale = 1 / depth at the pixel,
         offsets in [-max_offset, max_offset] pixel-metres (depth invariance).
Probes outside the image or on a missing pixel read a large constant (per channel): the feature
images from `feature_images` already hold that constant at missing pixels, so a probe is one
bounds check and one read.

Random tests come from a counter-based generator (splitmix64 of seed, node, test index), so the
candidate set of a node does not depend on how numba schedules its threads.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

KINDS = ("depth2", "depth3", "curvature1")
DEPTH, CURVATURE = 0, 1
MODES = ("bbox", "pixel")

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
_INV53 = 1.0 / 9007199254740992.0

# Hot loops run in functions compiled without numba's reference counting (NRT): with it, every
# array handed to an inlined helper costs atomic incref/decref pairs, measured at 70 ns per test
# response instead of 7 ns. Such kernels must not allocate; their callers pass every buffer.
kernel = njit(_nrt=False, cache=True)
inline = njit(inline="always", cache=True)


@inline
def mix64(z):
    """splitmix64 finaliser: a well-mixed 64-bit hash of z (uint64)."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@inline
def uniform(state):
    """(next state, uniform float in [0, 1))."""
    state = state + _GOLDEN
    return state, float(mix64(state) >> _S11) * _INV53


@inline
def stream(seed, a, b):
    """Independent generator state for (seed, a, b), e.g. (tree seed, node id, test index)."""
    s = mix64(np.uint64(seed) + _GOLDEN * np.uint64(a + 1))
    return mix64(s ^ (_GOLDEN * np.uint64(b + 1) + np.uint64(0x632BE59BD9B4E019)))


@inline
def random_test(state, kind_cdf, lo, hi, pars, j):
    """Draw test j into pars[j] (u_row, u_col, v_row, v_col, t); returns (state, kind)."""
    state, r = uniform(state)
    kind = 0
    while kind < kind_cdf.shape[0] - 1 and r >= kind_cdf[kind]:
        kind += 1
    for i in range(4):
        state, r = uniform(state)
        pars[j, i] = lo + (hi - lo) * r
    state, r = uniform(state)
    pars[j, 4] = r
    return state, kind


@inline
def feature(X, img, frames, i, kind, pars, j, outside):
    """Response of test j (pars[j], kind) on sample i (image img, frame frames[i]).

    X (N, 2, H, W) feature images. Flat code, arrays indexed and never sliced (see `kernel`)."""
    H = X.shape[2]
    W = X.shape[3]
    r0, c0, sr, sc = frames[i, 0], frames[i, 1], frames[i, 2], frames[i, 3]
    urf = r0 + pars[j, 0] * sr
    ucf = c0 + pars[j, 1] * sc
    ur = int(np.floor(urf))
    uc = int(np.floor(ucf))
    inu = ur >= 0 and uc >= 0 and ur < H and uc < W
    if kind == 2:
        return X[img, 1, ur, uc] if inu else outside[1]
    vrf = r0 + pars[j, 2] * sr
    vcf = c0 + pars[j, 3] * sc
    vr = int(np.floor(vrf))
    vc = int(np.floor(vcf))
    du = X[img, 0, ur, uc] if inu else outside[0]
    dv = X[img, 0, vr, vc] if (vr >= 0 and vc >= 0 and vr < H and vc < W) else outside[0]
    if kind == 0:
        return du - dv
    t = pars[j, 4]
    wr = int(np.floor(urf + t * (vrf - urf)))
    wc = int(np.floor(ucf + t * (vcf - ucf)))
    dw = X[img, 0, wr, wc] if (wr >= 0 and wc >= 0 and wr < H and wc < W) else outside[0]
    return du + dv - 2.0 * dw


@kernel
def _bank_rows(X, img, frames, kinds, pars, outside, i0, i1, out):
    for i in range(i0, i1):
        for j in range(kinds.shape[0]):
            out[i, j] = feature(X, img[i], frames, i, kinds[j], pars, j, outside)


@njit(parallel=True, cache=True)
def _bank(X, img, frames, kinds, pars, outside):
    n = img.shape[0]
    out = np.empty((n, kinds.shape[0]), np.float32)
    step = 64
    for b in prange((n + step - 1) // step):
        _bank_rows(X, img, frames, kinds, pars, outside, b * step, min(n, b * step + step), out)
    return out


@njit(cache=True)
def _draw(seed, n, kind_cdf, lo, hi):
    kinds = np.empty(n, np.int8)
    p = np.empty((n, 5), np.float64)
    for j in range(n):
        st = stream(seed, -1, j)
        st, k = random_test(st, kind_cdf, lo, hi, p, j)
        kinds[j] = k
    return kinds, p


# --- Python-side helpers (validation, layout) -------------------------------------------------


def kind_cdf(test_mix) -> np.ndarray:
    """Cumulative probabilities of the three test kinds from relative weights (config test_mix)."""
    w = np.asarray(test_mix, np.float64).ravel()
    if w.shape != (len(KINDS),) or (w < 0).any() or w.sum() <= 0 or not np.isfinite(w).all():
        raise ValueError(f"test_mix must be {len(KINDS)} non-negative weights for {KINDS}, got {test_mix!r}")
    c = np.cumsum(w / w.sum())
    c[-1] = 1.0
    return c


def offset_range(mode: str, max_offset: float | None = None) -> tuple[float, float]:
    """Where random offsets are drawn: [0, 1] of the bbox, or +-max_offset pixel-metres."""
    if mode == "bbox":
        return 0.0, 1.0
    if mode == "pixel":
        if max_offset is None or not float(max_offset) > 0:
            raise ValueError(f"pixel offset mode needs max_offset > 0 (pixel-metres), got {max_offset!r}")
        return -float(max_offset), float(max_offset)
    raise ValueError(f"offset mode must be one of {MODES}, got {mode!r}")


def feature_images(depth_ch, curvature_ch, *, outside_depth: float, outside_curvature: float) -> np.ndarray:
    """Stack C1 and |C2| into (N, 2, H, W) float32, the large constants written at missing pixels.

    depth_ch, curvature_ch: (H, W) or (N, H, W); missing = depth_ch == 0.
    """
    d = np.asarray(depth_ch, np.float32)
    c = np.asarray(curvature_ch, np.float32)
    if d.ndim == 2:
        d, c = d[None], c[None]
    if d.ndim != 3 or d.shape != c.shape:
        raise ValueError(f"depth and curvature channels must both be (H, W) or (N, H, W) of the same shape, "
                         f"got {np.shape(depth_ch)} and {np.shape(curvature_ch)}")
    X = np.empty((d.shape[0], 2) + d.shape[1:], np.float32)
    miss = d <= 0
    X[:, DEPTH] = np.where(miss, np.float32(outside_depth), d)
    X[:, CURVATURE] = np.where(miss, np.float32(outside_curvature), np.abs(c))
    return X


def outside_values(*, outside_depth: float, outside_curvature: float) -> np.ndarray:
    return np.array([outside_depth, outside_curvature], np.float32)


def bbox_frames(bboxes, mirror=None) -> np.ndarray:
    """Frames for bbox mode from (n, 4) boxes (row0, col0, height, width) in pixels.

    mirror (n,) bool: read the box right-to-left (a left-right mirrored sample, no image copy)."""
    b = np.asarray(bboxes, np.float32).reshape(-1, 4)
    if (b[:, 2:] <= 0).any():
        raise ValueError("bounding boxes need positive height and width")
    fr = np.stack([b[:, 0], b[:, 1], b[:, 2], b[:, 3]], 1).astype(np.float32)
    if mirror is not None:
        m = np.asarray(mirror, bool)
        fr[m, 1] = b[m, 1] + b[m, 3]
        fr[m, 3] = -b[m, 3]
    return np.ascontiguousarray(fr)


def pixel_frames(rows, cols, ref_depth) -> np.ndarray:
    """Frames for pixel mode: the pixel centre, offsets scaled by 1 / reference depth (metres)."""
    r = np.asarray(rows, np.float32)
    c = np.asarray(cols, np.float32)
    z = np.asarray(ref_depth, np.float32)
    if not (r.shape == c.shape == z.shape) or r.ndim != 1:
        raise ValueError(f"rows, cols and ref_depth must be 1D of one length, got {r.shape}, {c.shape}, {z.shape}")
    if (z <= 0).any() or not np.isfinite(z).all():
        raise ValueError("reference depths must be finite and > 0 (see channels.reference_depth)")
    s = (1.0 / z).astype(np.float32)
    return np.ascontiguousarray(np.stack([r + 0.5, c + 0.5, s, s], 1).astype(np.float32))


def check_samples(X, img, frames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate and make contiguous the (feature images, image index, frame) triple."""
    if not isinstance(X, np.ndarray) or X.ndim != 4 or X.shape[1] != 2 or X.dtype != np.float32:
        raise ValueError(f"feature images must be float32 (N, 2, H, W) (see feature_images), got "
                         f"{getattr(X, 'dtype', type(X))} {getattr(X, 'shape', '')}")
    img = np.ascontiguousarray(img, np.int32).ravel()
    frames = np.ascontiguousarray(frames, np.float32)
    if frames.shape != (img.shape[0], 4):
        raise ValueError(f"frames must be (n, 4) for n = {img.shape[0]} samples, got {frames.shape}")
    if img.size and (img.min() < 0 or img.max() >= X.shape[0]):
        raise ValueError(f"image indices must lie in [0, {X.shape[0]}), got [{img.min()}, {img.max()}]")
    return np.ascontiguousarray(X), img, frames


def random_tests(n: int, *, seed: int, test_mix, mode: str, max_offset: float | None = None):
    """n random tests (kinds (n,) int8, params (n, 5) float64), the same for the same seed."""
    if int(n) < 1:
        raise ValueError(f"number of tests must be >= 1, got {n}")
    lo, hi = offset_range(mode, max_offset)
    return _draw(np.uint64(int(seed) & 0xFFFFFFFFFFFFFFFF), int(n), kind_cdf(test_mix), lo, hi)



def evaluate_tests(X, img, frames, kinds, pars, *, outside) -> np.ndarray:
    """Responses (n_samples, n_tests) float32 of a fixed bank of tests (e.g. for scikit-learn)."""
    X, img, frames = check_samples(X, img, frames)
    kinds = np.ascontiguousarray(kinds, np.int8)
    pars = np.ascontiguousarray(pars, np.float64)
    if pars.shape != (kinds.shape[0], 5):
        raise ValueError(f"test params must be (n_tests, 5), got {pars.shape}")
    return _bank(X, img, frames, kinds, pars, np.asarray(outside, np.float32))
