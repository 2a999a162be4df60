"""Score trained checkpoints on the validation split of the dataset a train.py config names, with
the training run's own validation metrics, so that models trained on different datasets (e.g.
before and after a world change) are compared on the same held-out training-towel frames.

    python scripts/validate_checkpoint.py --model edge_unet \
        outputs/runs_presettle/edge_unet_scale/checkpoints/best-*.ckpt \
        outputs/runs/edge_unet_scale/checkpoints/best-*.ckpt [-- datamodule.val_frames=32]

--model is the train.py model config (edge_unet, local_patch, global_fcn, corner_state,
corner_locator); anything after `--` is a train.py override. Only the training towel's validation
configurations are read (never cloths a-d).
"""
from __future__ import annotations

import argparse
import sys

import unfolding  # noqa: F401  (import-order guard)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--model", required=True, help="train.py model config name")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args(argv)

    import hydra
    import lightning.pytorch as pl
    import torch

    from clothsim.configs import compose

    torch.set_num_threads(a.threads)
    cfg = compose("train", [f"model={a.model}", "logger=[]", "callbacks=none", *extra])
    pl.seed_everything(int(cfg.seed), workers=True)
    dm = hydra.utils.instantiate(cfg.datamodule)
    if a.model in ("corner_state", "corner_locator"):
        from unfolding.statetrain import load_checkpoint

        load = lambda p: load_checkpoint(p, kind=a.model)   # refuses another kind itself
    else:
        from edgenet.lit import load_checkpoint as load_edges

        def load(p):
            m = load_edges(p)
            if m.kind != a.model:
                raise ValueError(f"{p} holds a {m.kind} model, not {a.model}")
            return m
    trainer = pl.Trainer(accelerator="cpu", devices=1, logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False)
    print(f"validation split of {cfg.dataset_dir} (model={a.model}, seed {cfg.seed})")
    for p in a.checkpoints:
        res = trainer.validate(load(p), datamodule=dm, verbose=False)[0]
        row = "  ".join(f"{k} {v:.4f}" for k, v in sorted(res.items()))
        print(f"{p}: {row}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
