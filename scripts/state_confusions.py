"""What the corner-state classifier saw where it confused two states: the net's input windows of the
lateral points whose true state is TRUE and which it read as READ, beside points of the same true
state that it read right and points of READ that it read right (what READ looks like), as one PNG (grey: the cloth's depth, darker nearer; green physical and red
non-physical edge pixels; the right side's windows mirrored, as the net sees them; the lateral point
sits at the window's outer edge, mid-height).

    python scripts/state_confusions.py data/heldout_train_s2 --state-model models/corner_state.onnx \
        --true forward_hidden --read folded_backward --out docs/state_confusions_hidden_backward.png

Prints how many points of TRUE there are, how many were read READ and how many right.
"""
from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

import unfolding  # noqa: F401  (import before clothsim)
from clothsim.dataset import Dataset, write_png_atomic
from clothsim.states import STATE_NAMES


def window_picture(x: np.ndarray, scale: int = 2) -> np.ndarray:
    """(S * scale, S * scale, 3) uint8 RGB of one lateral_input window (its first four channels)."""
    depth, sil, phys, nonphys = x[0], x[1] > 0.5, x[2] > 0, x[3] > 0
    grey = np.where(sil, 150 + 80 * np.clip(depth, -1, 1), 25).astype(np.uint8)
    im = np.repeat(grey[..., None], 3, 2)
    im[phys] = (0, 220, 0)
    im[nonphys] = (230, 30, 30)
    return cv2.resize(im, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)


def sheet(tiles: list[tuple[np.ndarray, str]], cols: int, title: str) -> np.ndarray:
    """Tiles in rows of cols, each with its caption below, under a title line."""
    if not tiles:
        tiles = [(np.zeros((40, 160, 3), np.uint8), "none")]
    h, w = tiles[0][0].shape[:2]
    cap = 14
    rows = -(-len(tiles) // cols)
    out = np.full((22 + rows * (h + cap + 4), cols * (w + 4), 3), 255, np.uint8)
    cv2.putText(out, title, (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for k, (im, text) in enumerate(tiles):
        r, c = divmod(k, cols)
        y, x = 22 + r * (h + cap + 4), c * (w + 4)
        out[y:y + im.shape[0], x:x + im.shape[1]] = im
        cv2.putText(out, text, (x + 2, y + h + cap - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def collect(ds, views, sm, true: int, read: int, source: str, limit: int):
    """({"points", "read", "right"}: counts of `true`'s points, those read as `read` and those read
    right; [(window, caption)] of the first `limit` read as `read`, the same of those read right, and
    of `read`'s points read right)."""
    from unfolding.statenet import lateral_input

    counts, wrong, right, other = {"points": 0, "read": 0, "right": 0}, [], [], []
    for i in range(len(ds)):
        c = ds.configuration(i)
        for v in range(c["depth"].shape[0]):
            gt = {s: int(c[f"{s}_state"][v]) for s in ("left", "right")}
            if true not in gt.values() and (read not in gt.values() or len(other) >= limit):
                continue
            view = views.read(c, v, source)
            pr = sm.probabilities(*view)
            for s in ("left", "right"):
                if s not in pr or gt[s] not in (true, read):
                    continue
                got = int(np.argmax(pr[s]))
                if gt[s] == true:
                    counts["points"] += 1
                    counts["read"] += got == read
                    counts["right"] += got == true
                    keep = wrong if got == read else right if got == true else None
                else:
                    keep = other if got == read else None
                if keep is None or len(keep) >= limit:
                    continue
                x = lateral_input(view.depth, view.z_ee, view.analysis["mask"], view.rows, view.cols, view.prob,
                                  view.analysis[s].pixel, s, sm.cfg)
                keep.append((window_picture(x), f"c{i} v{v} {s[0]} P={pr[s][got]:.2f}"))
    return counts, wrong, right, other


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--state-model", required=True, help="corner-state ONNX (train.py model=corner_state)")
    ap.add_argument("--own", default="models/own.onnx", help="the own edge model's ONNX (for --edges own)")
    ap.add_argument("--edges", choices=("own", "exact"), default="own")
    ap.add_argument("--true", required=True, choices=STATE_NAMES)
    ap.add_argument("--read", required=True, choices=STATE_NAMES)
    ap.add_argument("--max", type=int, default=24, help="windows drawn per group")
    ap.add_argument("--cols", type=int, default=8)
    ap.add_argument("--out", required=True, help="PNG to write")
    a = ap.parse_args(argv)
    if a.true == a.read:
        ap.error("--true and --read must differ")
    from unfolding.statenet import CornerStateModel
    from unfolding.views import ViewReader

    try:
        ds = Dataset(a.dataset)
        sm = CornerStateModel(a.state_model)
        views = ViewReader(own=a.own if a.edges == "own" else None)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    t, r = STATE_NAMES.index(a.true), STATE_NAMES.index(a.read)
    k, wrong, right, other = collect(ds, views, sm, t, r, a.edges, a.max)
    print(f"{a.dataset}: {k['points']} {a.true} points ({a.edges} edges): {k['read']} read {a.read}, "
          f"{k['right']} read right; drawn {len(wrong)} and {len(right)} (at most {a.max} each)")
    parts = [sheet(wrong, a.cols, f"true {a.true}, read {a.read}"),
             sheet(right, a.cols, f"true {a.true}, read right"),
             sheet(other, a.cols, f"true {a.read}, read right")]
    w = max(p.shape[1] for p in parts)
    pad = lambda im: np.pad(im, ((0, 0), (0, w - im.shape[1]), (0, 0)), constant_values=255)
    write_png_atomic(a.out, np.concatenate([pad(p) for p in parts]))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
