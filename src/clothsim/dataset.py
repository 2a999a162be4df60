"""Dataset files: one compressed .npz per settled configuration (all its views), plus manifest.json.

Arrays per configuration file (V views): depth_mm (V,H,W) uint16, Kinect-style millimetres,
0 = missing; labels / labels_exact (V,H,W) uint8 class maps (0 background, 1 physical,
2 non-physical; V_d = labels > 0); paint (V,H,W) bool painted-hem mask; rgb (V,H,W,3) the
painted-hem colour image (labels only); intrinsics (V,3,3); extrinsics (V,4,4) camera-to-world;
gripper_poses (V,2,7); z_ee, angle (V,); per-view ground truth left/right_state, *_pixel,
corner_pixels (V,4,2), corner_visible (V,4); held0/held1 vertex ids; meta (JSON bytes).
"""
from __future__ import annotations

import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np

FORMAT_VERSION = 1
_NAME = re.compile(r"^cfg_(\d{6})\.npz$")


def config_path(out, index: int) -> Path:
    return Path(out) / f"cfg_{index:06d}.npz"


def usual_mode(tmp) -> None:
    """mkstemp makes its file private (0600); a finished file gets the permissions that open()
    would have given it (0666 less the umask), so that datasets, models and tables stay readable
    by whoever could read the folder."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)


def _write_atomic(path, write, mode: str) -> None:
    """Write to a temp file in the same folder, fsync, then rename: a reader sees the old file or
    the whole new one, never a part."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        usual_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_npz_atomic(path, arrays: dict, compressed: bool = True) -> None:
    _write_atomic(path, lambda f: (np.savez_compressed if compressed else np.savez)(f, **arrays), "wb")


def write_json_atomic(path, obj) -> None:
    _write_atomic(path, lambda f: json.dump(obj, f, indent=2, sort_keys=True), "w")


def write_bytes_atomic(path, data: bytes) -> None:
    """A copied file (a released model) as a whole or not at all."""
    _write_atomic(path, lambda f: f.write(data), "wb")


def write_text_atomic(path, text: str) -> None:
    """Result files (tables, CSV, config.yaml) as a whole or not at all."""
    _write_atomic(path, lambda f: f.write(text), "w")


def write_png_atomic(path, rgb: np.ndarray) -> None:
    """An RGB (H, W, 3) uint8 image as a PNG (cv2.imwrite picks its format from the name, so the
    image is encoded first and the bytes written atomically)."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"could not encode a {getattr(rgb, 'shape', '?')} image as PNG for {path}")
    _write_atomic(path, lambda f: f.write(buf.tobytes()), "wb")


def save_figure_atomic(fig, path, **kw) -> None:
    """A matplotlib figure, its format from the path's suffix, written atomically."""
    fmt = Path(path).suffix.lstrip(".") or "png"
    _write_atomic(path, lambda f: fig.savefig(f, format=fmt, **kw), "wb")


def read_jsonl(path, repair: bool = False) -> list[dict]:
    """Rows of an append-only JSON-lines file. A run killed mid-write leaves a cut last line: it
    is dropped (and, with repair=True, cut from the file so that appends start on a fresh line).
    A bad line anywhere else is an error, not something to skip."""
    path = Path(path)
    if not path.exists():
        return []
    raw = path.read_bytes()
    lines = raw.split(b"\n")
    rows, good = [], 0
    for k, line in enumerate(lines):
        if not line.strip():
            good += len(line) + 1
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if any(l.strip() for l in lines[k + 1:]):
                raise ValueError(f"{path}: line {k + 1} is not JSON (and is not the last line)") from None
            if repair:
                with path.open("r+b") as f:
                    f.truncate(good)
            return rows
        good += len(line) + 1
    if repair and raw and not raw.endswith(b"\n"):
        with path.open("ab") as f:
            f.write(b"\n")
    return rows


def clean_temp(out) -> None:
    for p in Path(out).glob("*.tmp"):
        p.unlink()


def existing_indices(out) -> set[int]:
    return {int(m.group(1)) for p in Path(out).iterdir() if (m := _NAME.match(p.name))}


def load_configuration(path) -> dict:
    """All arrays of one configuration file, with `meta` decoded and `depth` in metres."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no dataset file {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise ValueError(f"{path} is not a readable dataset file: {e}") from None
    out["meta"] = json.loads(out["meta"].tobytes().decode())
    out["depth"] = out["depth_mm"].astype(np.float32) / 1000.0
    return out


def held_pixel(configuration: dict, view: int) -> np.ndarray:
    """(col, row) image point of the presenting hand (gripper 0) in one stored view: what the policy
    passes corner analysis as held_px, from the pose the robot would report."""
    from clothsim.camera import project

    c = configuration
    return project(c["gripper_poses"][view][None, 0, :3].astype(float), c["intrinsics"][view].astype(float),
                   c["extrinsics"][view].astype(float))[0][0]


# Several datasets trained together keep their configurations apart (train/val splits by configuration)
# by offsetting dataset j's configuration indices by CONFIG_OFFSET * j; cfg_NNNNNN names allow fewer.
CONFIG_OFFSET = 100_000


def distinct_configurations(parts) -> np.ndarray:
    """The configuration indices of several datasets as one array, part j offset by CONFIG_OFFSET * j."""
    out = []
    for j, p in enumerate(parts):
        p = np.asarray(p)
        if p.size and (p.min() < 0 or p.max() >= CONFIG_OFFSET):
            raise ValueError(f"configuration indices of dataset part {j} span {p.min()}..{p.max()}, "
                             f"expected 0..{CONFIG_OFFSET - 1} so that parts stay distinct")
        out.append(p.astype(np.int64) + CONFIG_OFFSET * j)
    return np.concatenate(out) if out else np.zeros(0, np.int64)


class Dataset:
    """Read access to a generated dataset directory, frame by frame."""

    def __init__(self, root):
        self.root = Path(root)
        mp = self.root / "manifest.json"
        if not mp.exists():
            raise FileNotFoundError(f"{self.root} has no manifest.json: not a dataset (run python -m clothsim.generate)")
        self.manifest = json.loads(mp.read_text())
        if self.manifest.get("format") != FORMAT_VERSION:
            raise ValueError(f"{self.root}: dataset format {self.manifest.get('format')} != {FORMAT_VERSION}")
        self.files = sorted(config_path(self.root, i) for i in existing_indices(self.root))

    def __len__(self) -> int:
        return len(self.files)

    def configuration(self, i: int) -> dict:
        return load_configuration(self.files[i])

    def meta(self, i: int) -> dict:
        """Configuration i's metadata (seed, shape change, physics factors) without its arrays."""
        with np.load(self.files[i], allow_pickle=False) as z:
            return json.loads(z["meta"].tobytes().decode())

    def frames(self):
        """Yield (configuration index, view index, dict of that view's arrays)."""
        for i, f in enumerate(self.files):
            c = load_configuration(f)
            V = c["depth_mm"].shape[0]
            for v in range(V):
                yield i, v, {k: (a[v] if isinstance(a, np.ndarray) and a.ndim and a.shape[0] == V else a)
                             for k, a in c.items()}
