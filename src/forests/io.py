"""Saving and loading forests: plain arrays in an .npz plus one JSON meta blob, never pickles.

The meta blob records the format name and version, the forest class, every hyperparameter and
whatever the caller adds (e.g. the channel filter parameters a towel model was trained with).
Files are written to a temporary file in the same directory and renamed, so a reader never sees
a half-written model. Loading checks the format name, version and arrays, and turns every
failure (foreign npz, other version, truncated or corrupt file) into a ValueError naming the
file and what was expected.
"""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from clothsim.dataset import write_npz_atomic

FORMAT = "forests.model"
VERSION = 1


def _classes():
    from .forest import Forest
    from .hough import HoughForest

    return {"Forest": Forest, "HoughForest": HoughForest}


def _expected() -> str:
    return f"a forest model written by forests.io.save_model (format {FORMAT!r}, version {VERSION})"


def save_model(path, forest, *, meta: dict | None = None) -> Path:
    """Write `forest` (Forest or HoughForest) and a JSON-serialisable `meta` dict atomically."""
    path = Path(path)
    cls = type(forest).__name__
    if cls not in _classes():
        raise TypeError(f"can only save {sorted(_classes())}, got {cls}")
    blob = {"format": FORMAT, "version": VERSION, "class": cls, "hyper": forest.hyper, "meta": meta or {}}
    try:
        text = json.dumps(blob, sort_keys=True)
    except TypeError as e:
        raise TypeError(f"model meta must be JSON-serialisable (plain numbers, strings, lists, dicts): {e}") from None
    arrays = {k: np.asarray(v) for k, v in forest.arrays.items()}
    arrays["meta"] = np.frombuffer(text.encode(), np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_npz_atomic(path, arrays, compressed=False)
    return path


def load_model(path, *, expect_class: str | None = None):
    """(forest, meta) from a file written by save_model. ValueError on anything else."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no model file {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if "meta" not in names:
                raise ValueError(f"{path} is not a forest model: it has no 'meta' entry (arrays: {sorted(names)[:8]}); "
                                 f"expected {_expected()}")
            arrays = {k: z[k] for k in names}
    except ValueError as e:
        if str(path) in str(e):
            raise
        raise ValueError(f"{path} is not a readable forest model ({e}); expected {_expected()}") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise ValueError(f"{path} is truncated or corrupt ({type(e).__name__}: {e}); expected {_expected()}") from None
    try:
        blob = json.loads(arrays.pop("meta").tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: its meta entry is not JSON ({e}); expected {_expected()}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        got = blob.get("format") if isinstance(blob, dict) else type(blob).__name__
        raise ValueError(f"{path} has format {got!r}, not {FORMAT!r}; expected {_expected()}")
    if blob.get("version") != VERSION:
        raise ValueError(f"{path} is format {FORMAT!r} version {blob.get('version')!r}, this code reads version "
                         f"{VERSION}: retrain the model or use the matching code")
    classes = _classes()
    cls = blob.get("class")
    if cls not in classes:
        raise ValueError(f"{path}: unknown forest class {cls!r}; expected one of {sorted(classes)}")
    if expect_class is not None and cls != expect_class:
        raise ValueError(f"{path} holds a {cls}, expected a {expect_class}")
    try:
        forest = classes[cls](arrays, blob["hyper"])
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"{path}: inconsistent model contents ({e}); expected {_expected()}") from None
    _check_structure(path, forest)
    return forest, blob.get("meta", {})


def _check_structure(path, forest) -> None:
    """Node links must stay inside the arrays (a crafted or damaged file must not crash numba)."""
    a = forest.arrays
    n = len(a["kind"])
    for k in ("par", "thr", "left", "right", "depth", "counts", "value"):
        if len(a[k]) != n:
            raise ValueError(f"{path}: array {k!r} has {len(a[k])} rows for {n} nodes")
    split = a["kind"] >= 0
    if (a["kind"] > 2).any() or (a["kind"] < -1).any():
        raise ValueError(f"{path}: unknown test kinds")
    own = np.flatnonzero(split)
    for k in ("left", "right"):
        ch = a[k][split]
        # children always come after their parent: no link can leave the arrays or form a cycle
        if ch.size and (ch.max() >= n or (ch <= own).any()):
            raise ValueError(f"{path}: child links out of range")
    r = a["roots"]
    if r.size == 0 or r.min() < 0 or r.max() >= n:
        raise ValueError(f"{path}: tree roots out of range")
    if a["value"].shape[1:] != (forest.hyper["n_classes"],):
        raise ValueError(f"{path}: leaf distributions have shape {a['value'].shape[1:]}, expected "
                         f"({forest.hyper['n_classes']},)")
    if "votes" in a and len(a["vote_start"]) == n:
        end = a["vote_start"] + a["vote_count"]
        if (a["vote_start"] < 0).any() or (end > len(a["votes"])).any():
            raise ValueError(f"{path}: vote slices out of range")
