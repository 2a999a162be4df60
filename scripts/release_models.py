"""Copy trained ONNX models into the release folder (models/) and record them in its manifest, or
check a release. `python evaluate.py models=release` reads the released set.

  python scripts/release_models.py own=outputs/runs/edge_unet_pair/model.onnx \\
      corner_state=outputs/runs/corner_state/model.onnx --note own="make export-own-pair, ..."
  python scripts/release_models.py --check

configs/models/release.yaml names the released files (models=release); after adding a model, name
it there too (tests/test_release.py checks that the two agree).
"""
from __future__ import annotations

import argparse
import sys

import unfolding  # noqa: F401  (import before clothsim)


def _pairs(items, what):
    out = {}
    for s in items:
        name, sep, val = s.partition("=")
        if not sep or not name or not val:
            sys.exit(f"{what}: expected name=value, got {s!r}")
        out[name] = val
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("models", nargs="*", help="name=path.onnx, name one of local, global, own, corner_state, corner_locator")
    ap.add_argument("--note", action="append", default=[], help="name=text: how the model was made (recipe, budget, metric)")
    ap.add_argument("--out", default="models", help="the release folder (default models/)")
    ap.add_argument("--check", action="store_true", help="only check the release's files against its manifest")
    a = ap.parse_args(argv)
    from unfolding.release import check_release, write_release

    try:
        if a.check:
            if a.models or a.note:
                sys.exit("--check takes no models or notes")
            m = check_release(a.out)
            for name, e in sorted(m["models"].items()):
                print(f"{name:15s} {e['file']:20s} {e['bytes'] / 1e6:6.2f} MB  sha256 {e['sha256'][:12]}  OK")
            return 0
        models = _pairs(a.models, "models")
        m = write_release(models, a.out, notes=_pairs(a.note, "--note"))
    except (FileNotFoundError, ValueError) as e:
        sys.exit(str(e))
    print(f"released {sorted(models)} into {a.out}/ ({len(m['models'])} model(s) in the manifest)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
