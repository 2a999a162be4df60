"""Seed 003 Fig. 12 (bottom): validation loss and accuracy against the number of training frames.
Trains one model per size with the same budget and the same validation configurations.

    python scripts/dataset_size.py --model edge_unet --sizes 2 4 8 16 32 --minutes 4
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="edge_unet")
    ap.add_argument("--sizes", type=int, nargs="+", default=[2, 4, 8, 16, 32])
    ap.add_argument("--minutes", type=float, default=4.0, help="wall-clock budget per size")
    ap.add_argument("--epochs", type=int, default=None,
                    help="an epoch budget per size instead of --minutes (the same passes over each size's "
                         "data, whatever else shares the CPU)")
    ap.add_argument("--out", default=str(ROOT / "outputs/dataset_size"))
    ap.add_argument("--png", default=str(ROOT / "docs/accuracy_vs_dataset_size.png"))
    ap.add_argument("--extra", nargs="*", default=[])
    a = ap.parse_args()
    if a.epochs is not None and a.epochs < 1:
        ap.error(f"--epochs must be >= 1, got {a.epochs}")
    from plot_training import epochs

    from clothsim.dataset import write_json_atomic

    out = Path(a.out)
    results = []
    res_file = out / f"{a.model}.json"
    if res_file.exists():
        results = json.loads(res_file.read_text())
    budget = f"{a.minutes:g} min" if a.epochs is None else f"{a.epochs} epochs"
    # results from before the budget was recorded were all wall-clock budgets
    other = sorted(b for b in {r.get("budget", "minutes (unrecorded)") for r in results} - {budget}
                   if not (b == "minutes (unrecorded)" and a.epochs is None))
    if other:
        ap.error(f"{res_file} holds sizes trained with another budget ({', '.join(other)}), not {budget}: "
                 "give another --out")
    done = {r["configurations"] for r in results}
    mm = int(a.minutes)
    ss = int(round((a.minutes - mm) * 60))
    for n in a.sizes:
        if n in done:
            continue
        run = out / a.model / f"n{n:03d}"
        cmd = [sys.executable, str(ROOT / "train.py"), f"model={a.model}", f"datamodule.train_configurations={n}",
               *(["trainer.max_epochs=1000", f"trainer.max_time=00:00:{mm:02d}:{ss:02d}"] if a.epochs is None
                 else [f"trainer.max_epochs={a.epochs}", "trainer.max_time=null"]), "export_onnx=false",
               "callbacks.progress.refresh_rate=0", f"hydra.run.dir={run}", *a.extra]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True, cwd=ROOT)
        m = epochs(run)
        results.append({"configurations": n, "frames": None, "budget": budget, "epochs": int(m["val/acc"][0][-1]) + 1,
                        "best_val_acc": float(m["val/acc"][1].max()), "best_val_loss": float(m["val/loss"][1].min()),
                        "run": str(run)})
        out.mkdir(parents=True, exist_ok=True)
        write_json_atomic(res_file, results)      # the resume state: a kill leaves the old or new file
    import yaml
    for r in results:
        c = yaml.safe_load((Path(r["run"]) / "config.yaml").read_text())
        r["frames"] = r["configurations"] * int(c["data"]["views"])
    results.sort(key=lambda r: r["configurations"])
    write_json_atomic(res_file, results)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3), dpi=110)
    f = [r["frames"] for r in results]
    a1.plot(f, [r["best_val_loss"] for r in results], "o-")
    a2.plot(f, [100 * r["best_val_acc"] for r in results], "o-")
    for ax, t in ((a1, "best validation loss"), (a2, "best validation edge-pixel accuracy (%)")):
        ax.set_xscale("log")
        ax.set_xlabel("training frames")
        ax.set_title(f"{a.model}: {t}", fontsize=9)
        ax.grid(alpha=0.3)
    fig.suptitle(f"same validation configurations, {budget} per size", fontsize=8)
    fig.tight_layout()
    Path(a.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.png)
    for r in results:
        print(f"{r['configurations']:3d} configurations ({r['frames']} frames): {r['epochs']} epochs, "
              f"best val acc {100 * r['best_val_acc']:.2f} %, best val loss {r['best_val_loss']:.4f}")
    print(f"wrote {a.png}")


if __name__ == "__main__":
    main()
