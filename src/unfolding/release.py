"""A released model set: the ONNX files the controller reads, copied into one folder beside a
manifest (sha256, size, where each came from and how it was made). A fresh clone then runs the
closed loop with `evaluate.py models=release` instead of three hours of training, and a file that
changed without its manifest entry is refused."""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import subprocess
from pathlib import Path

from clothsim.dataset import write_bytes_atomic, write_json_atomic

MANIFEST = "MANIFEST.json"
FORMAT = "unfolding-release/1"
NAMES = ("local", "global", "own", "corner_state", "corner_locator")   # evaluate.py's models.<name>


def sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                              cwd=Path(__file__).parent).stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def read_manifest(folder) -> dict:
    """The manifest of folder; a clear error when it is missing or not a release manifest."""
    p = Path(folder) / MANIFEST
    if not p.is_file():
        raise FileNotFoundError(f"{p} is missing: {folder} is not a model release "
                                f"(write one with scripts/release_models.py)")
    try:
        m = json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{p} is not valid JSON ({e})") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT or not isinstance(m.get("models"), dict):
        raise ValueError(f"{p}: expected a manifest with format {FORMAT!r} and a 'models' mapping")
    return m


def write_release(models: dict, folder, *, notes: dict | None = None) -> dict:
    """Copy models ({name: ONNX path}, names from NAMES) into folder as <name>.onnx, each checked by
    onnx.checker first, and record them in the manifest (entries of other names are kept)."""
    import onnx

    notes = dict(notes or {})
    bad = [n for n in list(models) + list(notes) if n not in NAMES]
    if bad:
        raise ValueError(f"model names {bad} are not evaluate.py models; expected some of {list(NAMES)}")
    if not models:
        raise ValueError("nothing to release: give at least one name=path.onnx")
    stray = [n for n in notes if n not in models]
    if stray:
        raise ValueError(f"notes for {stray}, which are not released here")
    for name, src in models.items():
        if not Path(src).is_file():
            raise FileNotFoundError(f"{name}: {src} is not a file (the exported model.onnx of a train.py run)")
        try:
            onnx.checker.check_model(str(src), full_check=True)
        except Exception as e:   # onnx raises its own ValidationError or a protobuf DecodeError
            raise ValueError(f"{name}: {src} is not a valid ONNX model ({e})") from None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        manifest = read_manifest(folder)
    except FileNotFoundError:
        manifest = {"format": FORMAT, "models": {}}
    now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    commit = _git_commit()
    for name, src in models.items():
        dst = folder / f"{name}.onnx"
        write_bytes_atomic(dst, Path(src).read_bytes())
        manifest["models"][name] = {"file": dst.name, "sha256": sha256(dst), "bytes": dst.stat().st_size,
                                    "source": str(src), "released": now, "git_commit": commit,
                                    "note": notes.get(name, "")}
    write_json_atomic(folder / MANIFEST, manifest)
    return manifest


def check_release(folder) -> dict:
    """Every file in folder's manifest is there with its recorded sha256; returns the manifest."""
    folder = Path(folder)
    m = read_manifest(folder)
    for name, e in m["models"].items():
        if name not in NAMES:
            raise ValueError(f"{folder / MANIFEST}: {name!r} is not an evaluate.py model ({list(NAMES)})")
        f = folder / e["file"]
        if not f.is_file():
            raise FileNotFoundError(f"{f} ({name}) is listed in {folder / MANIFEST} but missing")
        got = sha256(f)
        if got != e["sha256"]:
            raise ValueError(f"{f} ({name}) has sha256 {got[:12]}..., the manifest records {e['sha256'][:12]}...: "
                             f"the file changed without a release (scripts/release_models.py)")
    return m
