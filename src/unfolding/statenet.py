"""A learned folding-pattern classifier for the lateral points (this project's addition).

Seed 003 reads the folding pattern off the edges that leave each lateral point (corners.analyse).
Measured on the test frames with the mesh's exact edge labels, that geometric reading is right
for only ~60 % of lateral points (scripts/lateral_accuracy.py), so the pattern itself is the
weak stage, not the edge classes. Here a small CNN reads it from a window around the lateral
point whose channels are what the robot has: the depth band, the silhouette and the edge
classes (physical / non-physical) from the edge classifier. The right point's window is mirrored
so that one net judges both sides. corners.analyse still gives the geometry to act on (the edge to
follow, the corner to grasp), unless the corner locator (CornerLocatorModel, a heat map on the
same window) names the corner: corners.locate's hem-following aims within 4 cm of a visible
forward fold's corner in under half of the training frames (scripts/grasp_aim.py).

This module is numpy + OpenCV + onnxruntime only (the controller's side); training lives in
unfolding.statetrain.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

INPUT_FORMAT = 2          # bump when lateral_input changes: exported models record it
CHANNELS = ("depth", "silhouette", "physical", "non_physical")


def channels(cfg: dict) -> tuple:
    """The input's channels: CHANNELS, plus "detail" when cfg["detail_m"] is set (the cloth's depth
    about its median in the window, / detail_m: a fold's centimetres of relief, which the depth
    channel's +-gamma scale makes a few hundredths), or CHANNELS again for a wider context window
    when cfg["context_rel"] is set (channel 4 is then the context's depth: the relief augmentation
    and test-time augmentation scale channel 4 as they do the detail channel)."""
    if cfg.get("detail_m") and cfg.get("context_rel"):
        raise ValueError("model.input.detail_m and model.input.context_rel cannot both be set: "
                         "each adds channels after the first four")
    if cfg.get("context_rel"):
        return CHANNELS + tuple(f"context_{c}" for c in CHANNELS)
    return CHANNELS + (("detail",) if cfg.get("detail_m") else ())


def window_bounds(point, side: str, window: int, lead: float):
    """(r0, c0) of the window's top-left corner: the window extends inward from the point."""
    c, r = int(point[0]), int(point[1])
    back = int(round(lead * window))
    c0 = c - back if side == "left" else c + back - window + 1
    return r - window // 2, c0


def window_size(mask, cfg: dict, context: bool = False) -> int:
    """Window side in pixels: a fixed fraction of the silhouette's height, so that a small or far
    cloth fills the window as the training towel does (clamped to [min_window_px, max_window_px]);
    context=True: the wider context window's (context_rel, clamped to [min_window_px, max_context_px])."""
    rows = np.flatnonzero(np.asarray(mask).any(1))
    h = rows[-1] - rows[0] + 1 if len(rows) else 0
    rel, top = (cfg["context_rel"], cfg["max_context_px"]) if context else (cfg["window_rel"], cfg["max_window_px"])
    w = int(round(float(rel) * h))
    return int(np.clip(w, int(cfg["min_window_px"]), int(top)))


def lateral_input(depth, z_ee: float, mask, rows, cols, prob, point, side: str, cfg: dict) -> np.ndarray:
    """(len(channels(cfg)), size, size) float32 input for one lateral point (the right side mirrored);
    with context_rel, the four channels of a wider window about the same point follow the first four."""
    x = _window_input(depth, z_ee, mask, rows, cols, prob, point, side, cfg, window_size(mask, cfg),
                      float(cfg.get("detail_m") or 0.0))
    if cfg.get("context_rel"):
        channels(cfg)                       # refuses detail_m with context_rel
        wide = _window_input(depth, z_ee, mask, rows, cols, prob, point, side, cfg,
                             window_size(mask, cfg, context=True), 0.0)
        x = np.concatenate([x, wide])
    return x


def _window_input(depth, z_ee: float, mask, rows, cols, prob, point, side: str, cfg: dict, window: int,
                  detail: float) -> np.ndarray:
    size = int(cfg["size"])
    H, W = depth.shape
    r0, c0 = window_bounds(point, side, window, float(cfg["lead"]))
    gamma, thr = float(cfg["gamma"]), float(cfg["threshold"])
    out = np.zeros((window, window, 5 if detail else 4), np.float32)
    rs0, cs0 = max(r0, 0), max(c0, 0)
    rs1, cs1 = min(r0 + window, H), min(c0 + window, W)
    if rs1 > rs0 and cs1 > cs0:
        m = np.asarray(mask[rs0:rs1, cs0:cs1], bool)
        d = depth[rs0:rs1, cs0:cs1]
        o = out[rs0 - r0:rs1 - r0, cs0 - c0:cs1 - c0]
        o[..., 0] = np.where(m, np.clip((d - z_ee) / gamma, -1, 1), 0)
        o[..., 1] = m
        if detail and m.any():
            o[..., 4] = np.where(m, np.clip((d - np.median(d[m])) / detail, -1, 1), 0)
        rows, cols, prob = np.asarray(rows), np.asarray(cols), np.asarray(prob)
        inside = (rows >= rs0) & (rows < rs1) & (cols >= cs0) & (cols < cs1)
        rr, cc, ph = rows[inside] - r0, cols[inside] - c0, prob[inside] > thr
        out[rr[ph], cc[ph], 2] = 1
        out[rr[~ph], cc[~ph], 3] = 1
    if side == "right":
        out = out[:, ::-1]
    # depth and silhouette area-averaged; an edge pixel marks every net pixel it touches
    # (OpenCV's area resize takes at most 4 channels)
    def area(a):
        return cv2.resize(np.ascontiguousarray(a), (size, size), interpolation=cv2.INTER_AREA).reshape(size, size, -1)

    res = np.concatenate([area(out[..., k:k + 4]) for k in range(0, out.shape[-1], 4)], -1)
    res[..., 2:4] = res[..., 2:4] > 0
    return np.ascontiguousarray(res.transpose(2, 0, 1))


def to_net(points, point, side: str, window: int, cfg: dict) -> np.ndarray:
    """(k, 2) frame pixels (col, row) -> (k, 2) net pixels (x, y) of lateral_input's window
    (mirrored for the right side, pixel centres kept)."""
    p = np.asarray(points, float).reshape(-1, 2)
    r0, c0 = window_bounds(point, side, window, float(cfg["lead"]))
    j, i = p[:, 0] - c0, p[:, 1] - r0
    if side == "right":
        j = window - 1 - j
    s = int(cfg["size"]) / window
    return np.stack([(j + 0.5) * s - 0.5, (i + 0.5) * s - 0.5], 1)


def to_frame(xy, point, side: str, window: int, cfg: dict) -> np.ndarray:
    """Inverse of to_net: (k, 2) net pixels (x, y) -> (k, 2) frame pixels (col, row)."""
    q = np.asarray(xy, float).reshape(-1, 2)
    r0, c0 = window_bounds(point, side, window, float(cfg["lead"]))
    s = int(cfg["size"]) / window
    j, i = (q[:, 0] + 0.5) / s - 0.5, (q[:, 1] + 0.5) / s - 0.5
    if side == "right":
        j = window - 1 - j
    return np.stack([j + c0, i + r0], 1)


def heat_peak(heat: np.ndarray, size: int) -> np.ndarray:
    """(x, y) in net pixels of a (h, h) heat map's peak: the arg-max cell refined by the
    probability-weighted centre of its 3x3 neighbourhood."""
    h = heat.shape[-1]
    i, j = np.unravel_index(int(np.argmax(heat)), heat.shape)
    i0, i1, j0, j1 = max(i - 1, 0), min(i + 2, h), max(j - 1, 0), min(j + 2, h)
    w = heat[i0:i1, j0:j1]
    yy, xx = np.mgrid[i0:i1, j0:j1]
    cy, cx = float((w * yy).sum() / w.sum()), float((w * xx).sum() / w.sum())
    stride = size / h
    return np.array([(cx + 0.5) * stride - 0.5, (cy + 0.5) * stride - 0.5])


class _LateralModel:
    """An exported net on lateral_input windows (train.py model=corner_state | corner_locator)."""

    kind = ""

    def __init__(self, path, threads: int | None = None):
        import onnxruntime as ort

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{self.kind} model {path} does not exist "
                                    f"(train one: python train.py model={self.kind})")
        so = ort.SessionOptions()
        if threads:
            so.intra_op_num_threads = int(threads)
        try:
            self.sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise ValueError(f"{path} is not a loadable ONNX model: {e}") from None
        meta = self.sess.get_modelmeta().custom_metadata_map
        if meta.get("kind") != self.kind:
            raise ValueError(f"{path} is a {meta.get('kind') or 'foreign'} model, not a {self.kind} model")
        if int(meta.get("input_format", -1)) != INPUT_FORMAT:
            raise ValueError(f"{path} was exported for {self.kind} input format {meta.get('input_format')}, "
                             f"this code builds format {INPUT_FORMAT}: re-train or re-export it")
        self.cfg = json.loads(meta["input"])

    def _run(self, depth, z_ee: float, rows, cols, prob, analysis: dict):
        """(sides, windows, outputs) for the lateral points of corners.analyse's output."""
        xs, sides = [], []
        for s in ("left", "right"):
            px = analysis[s].pixel
            if px[0] < 0:
                continue
            xs.append(lateral_input(depth, z_ee, analysis["mask"], rows, cols, prob, px, s, self.cfg))
            sides.append(s)
        if not xs:
            return [], 0, None
        return sides, window_size(analysis["mask"], self.cfg), self._infer(np.stack(xs))

    def _infer(self, x: np.ndarray):
        return self.sess.run(None, {"x": x})


def check_tta(tta) -> dict | None:
    """policy.state_tta: null, or {relief: [factors] | null, shift_px: int >= 0} (a clear error, not a KeyError)."""
    if tta is None:
        return None
    if not isinstance(tta, dict) or not set(tta) <= {"relief", "shift_px"}:
        raise ValueError(f"policy.state_tta must be null or a mapping with relief and shift_px, got {tta!r}")
    rel = tta.get("relief")
    if rel is not None and (not isinstance(rel, (list, tuple)) or not rel
                            or not all(isinstance(f, (int, float)) and f > 0 for f in rel)):
        raise ValueError(f"policy.state_tta.relief must be null or a list of factors > 0, got {rel!r}")
    k = tta.get("shift_px") or 0
    if not isinstance(k, int) or k < 0:
        raise ValueError(f"policy.state_tta.shift_px must be a whole number of net pixels >= 0, got {k!r}")
    return {"relief": [float(f) for f in rel] if rel else [1.0], "shift_px": int(k)}


def tta_views(x: np.ndarray, tta: dict | None) -> np.ndarray:
    """(V * N, C, S, S): each window as the net saw it in training (the recipe's augment): its depth
    relief scaled by each factor, and rolled by 0 and +-shift_px along each axis."""
    if tta is None:
        return x
    k = tta["shift_px"]
    shifts = [(0, 0)] + ([(k, 0), (-k, 0), (0, k), (0, -k)] if k else [])
    out = []
    for f in tta["relief"]:
        v = x.copy()
        v[:, 0] = np.clip(v[:, 0] * f, -1, 1)
        if v.shape[1] > 4:
            v[:, 4] = np.clip(v[:, 4] * f, -1, 1)
        out += [np.roll(v, s, axis=(2, 3)) for s in shifts]
    return np.concatenate(out)


class CornerStateModel(_LateralModel):
    """Exported corner-state classifier (train.py model=corner_state writes <run>/model.onnx).

    tta (policy.state_tta, off by default): average the probabilities over copies of each window
    augmented as in training (statetrain's augment: relief factors, shifts)."""

    kind = "corner_state"

    def __init__(self, path, threads: int | None = None, tta: dict | None = None):
        self.tta = check_tta(tta)
        super().__init__(path, threads)

    def _infer(self, x: np.ndarray):
        if self.tta is None:
            return super()._infer(x)
        p = self.sess.run(None, {"x": tta_views(x, self.tta)})[0]
        return [p.reshape(-1, len(x), p.shape[-1]).mean(0)]

    def probabilities(self, depth, z_ee: float, rows, cols, prob, analysis: dict) -> dict:
        """{side: (5,) class probabilities} for the lateral points of corners.analyse's output."""
        sides, _, out = self._run(depth, z_ee, rows, cols, prob, analysis)
        return {s: out[0][k] for k, s in enumerate(sides)}


class CornerLocatorModel(_LateralModel):
    """Exported corner locator (train.py model=corner_locator): where in the lateral point's window
    a free corner of the cloth (one adjacent to the held corner) lies, and whether one is there."""

    kind = "corner_locator"

    def locations(self, depth, z_ee: float, rows, cols, prob, analysis: dict) -> dict:
        """{side: ((col, row) frame pixel of the peak, P(a free corner in the window))}."""
        sides, window, out = self._run(depth, z_ee, rows, cols, prob, analysis)
        res = {}
        for k, s in enumerate(sides):
            xy = heat_peak(out[0][k], int(self.cfg["size"]))
            px = to_frame(xy, analysis[s].pixel, s, window, self.cfg)[0]
            res[s] = ((int(round(px[0])), int(round(px[1]))), float(out[1][k]))
        return res
