"""The controller's perception: ONNX models run with onnxruntime; imports neither torch nor the
training code. OnnxPerception(local=..., global_=..., own=...).predict(depth, z_ee, method)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .pipeline import EdgePipeline, check_fusion
from .preprocess import Preprocess, pad_for_patches, patches

FORMAT = "edgenet-onnx/1"
KINDS = {"local": "local_patch", "global": "global_fcn", "own": "edge_unet"}


def _positive_int(name: str, v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be {what}, got {v!r}")
    return int(v)


def _session(path, expect_kind: str, threads: int | None):
    import onnxruntime as ort

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ONNX model {path} does not exist")
    if threads is not None:
        _positive_int("threads", threads, "None or an integer >= 1")
    so = ort.SessionOptions()
    if threads:
        so.intra_op_num_threads = int(threads)
    try:
        s = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    except Exception as e:
        raise ValueError(f"{path} is not a loadable ONNX model: {type(e).__name__}: {e}") from None
    meta = s.get_modelmeta().custom_metadata_map
    if meta.get("format") != FORMAT:
        raise ValueError(f"{path} is not an edgenet export (metadata format {meta.get('format')!r}, "
                         f"expected {FORMAT!r})")
    if meta.get("kind") != expect_kind:
        raise ValueError(f"{path} holds a {meta.get('kind')!r} model, expected {expect_kind!r}")
    lost = [k for k in ("preprocess", "patch") if k not in meta]
    if lost:
        raise ValueError(f"{path}: the edgenet metadata lacks {lost}; export it again with edgenet.export")
    return s, meta


class OnnxPerception(EdgePipeline):
    def __init__(self, *, local=None, global_=None, own=None, beta: float, threshold: float,
                 threads: int | None = None, batch: int = 1024):
        self.beta, self.threshold = check_fusion(beta, threshold)
        self.batch = _positive_int("batch", batch, "an integer >= 1 (patches per onnxruntime call)")
        self.sessions, pps = {}, set()
        for name, p in (("local", local), ("global", global_), ("own", own)):
            if p is None:
                continue
            s, meta = _session(p, KINDS[name], threads)
            self.sessions[name] = (s, meta)
            pps.add(meta["preprocess"])
        if not self.sessions:
            raise ValueError("give at least one ONNX model (local=, global_=, own=)")
        if len(pps) > 1:
            raise ValueError(f"models were exported with different preprocessing: {sorted(pps)}")
        self.pp = Preprocess.from_dict(json.loads(pps.pop()))
        self.available = tuple(self.sessions)

    def _local(self, x, rows, cols):
        s, meta = self.sessions["local"]
        P = int(meta["patch"])
        xp = pad_for_patches(x.astype(np.float32), P, self.pp.background)
        out = np.empty(len(rows), np.float32)
        for i in range(0, len(rows), self.batch):
            h = np.ascontiguousarray(patches(xp, rows[i:i + self.batch], cols[i:i + self.batch], P)[:, None])
            out[i:i + self.batch] = s.run(None, {"patches": h})[0]
        return out

    def _global(self, xb):
        s, _ = self.sessions["global"]
        return s.run(None, {"x": np.ascontiguousarray(xb[None, None], np.float32)})[0][0]

    def _own(self, xb, vb):
        s, _ = self.sessions["own"]
        return s.run(None, {"x": np.stack([xb, vb]).astype(np.float32)[None]})[0][0]
