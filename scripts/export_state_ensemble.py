"""Export several corner-state checkpoints as one ONNX model that averages their probabilities.

    python scripts/export_state_ensemble.py outputs/runs/corner_state/checkpoints/best-18.ckpt \
        outputs/runs/corner_state_seed1/checkpoints/best-*.ckpt --out outputs/runs/corner_state_ens/model.onnx

The controller reads it like a single model (models.corner_state=<out>). `make
train-corner-state-ensemble` trains the members and runs this.
"""
from __future__ import annotations

import argparse
import sys

import unfolding  # noqa: F401  (import before clothsim)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="train.py model=corner_state checkpoints (best-*.ckpt)")
    ap.add_argument("--out", required=True, help="the ensemble's model.onnx")
    a = ap.parse_args(argv)
    from unfolding.statetrain import export_ensemble

    print(f"exported {export_ensemble(a.checkpoints, a.out)} ({len(a.checkpoints)} members)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
