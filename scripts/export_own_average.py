"""Export own-model (edge_unet) checkpoints as one ONNX model that averages their P(physical),
each also read on the mirrored frame with --flip (test-time averaging).

    python scripts/export_own_average.py outputs/runs/edge_unet_scale/checkpoints/best-*.ckpt --flip \\
        --out outputs/runs/edge_unet_flip/model.onnx

The controller and evaluate.py read the result like any own model (models.own=<out>).
`make export-own-flip` runs this on the own model.
"""
from __future__ import annotations

import argparse
import sys

import unfolding  # noqa: F401  (import before clothsim)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="train.py model=edge_unet checkpoints (best-*.ckpt)")
    ap.add_argument("--flip", action="store_true", help="also average each net's reading of the mirrored frame")
    ap.add_argument("--out", required=True, help="the averaged model.onnx")
    a = ap.parse_args(argv)
    from edgenet.export import export_own_average

    try:
        out = export_own_average(a.checkpoints, a.out, flip=a.flip)
    except (FileNotFoundError, ValueError) as e:
        sys.exit(str(e))
    print(f"exported {out} ({len(a.checkpoints)} member(s), flip={a.flip})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
