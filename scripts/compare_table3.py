"""Two Table 3 runs of one method side by side, paired over the test configurations: each cloth's
accuracy in both runs and the interval of their difference (evaluate.py's configuration bootstrap,
table3_bootstrap's resamples and seed, the same draws for both), and how many configurations each
run reads better. The runs must have scored the same frames (the same configurations and pixels).

    python scripts/compare_table3.py outputs/evaluate/t3_30_recipe35 outputs/evaluate/t3_30_soft35 [--method own]
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from edgenet.evaluation import configuration_bootstrap


def per_configuration(run: Path, method: str) -> dict:
    """{cloth: {configuration: (right pixels, pixels)}} from a run's table3_configurations.csv."""
    path = run / "table3_configurations.csv"
    if not path.exists():
        raise SystemExit(f"{run}: no table3_configurations.csv (an evaluate.py stages=[table3] output folder expected)")
    out: dict = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row["method"] == method:
                n = int(row["pixels"])
                out.setdefault(row["cloth"], {})[int(row["configuration"])] = (round(float(row["accuracy"]) * n), n)
    if not out:
        raise SystemExit(f"{path}: no rows for method {method!r}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("baseline", type=Path)
    ap.add_argument("candidate", type=Path)
    ap.add_argument("--method", default="own")
    ap.add_argument("--resamples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--level", type=float, default=0.95)
    a = ap.parse_args(argv)
    base, cand = per_configuration(a.baseline, a.method), per_configuration(a.candidate, a.method)
    if set(base) != set(cand):
        raise SystemExit(f"the runs scored other cloths: {sorted(base)} against {sorted(cand)}")
    print(f"{a.method}: {a.baseline} (baseline) against {a.candidate}; % of edge pixels right; "
          f"{100 * a.level:g} % interval of candidate - baseline over configurations")
    for cloth in sorted(base):
        keys = sorted(base[cloth])
        if keys != sorted(cand[cloth]) or any(base[cloth][k][1] != cand[cloth][k][1] for k in keys):
            raise SystemExit(f"cloth {cloth}: the runs scored other configurations or pixels; not the same frames")
        counts = {name: (np.array([d[cloth][k][0] for k in keys]), np.array([d[cloth][k][1] for k in keys]))
                  for name, d in (("baseline", base), ("candidate", cand))}
        _, diff = configuration_bootstrap(counts, a.resamples, a.seed, a.level, pairs=(("candidate", "baseline"),))
        lo, hi = diff[("candidate", "baseline")]
        acc = {m: c[0].sum() / c[1].sum() for m, c in counts.items()}
        per = counts["candidate"][0] / counts["candidate"][1] - counts["baseline"][0] / counts["baseline"][1]
        print(f"  {cloth}: {100 * acc['baseline']:.2f} -> {100 * acc['candidate']:.2f}  "
              f"({100 * (acc['candidate'] - acc['baseline']):+.2f} [{100 * lo:+.2f}, {100 * hi:+.2f}]); "
              f"{len(keys)} configurations, better {int((per > 0).sum())}, worse {int((per < 0).sum())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
