"""Seed 003's dual edge classifier (local patch CNN, global deep-supervised FCN, fusion) and the
project's own single-pass model: depth frame -> physical / non-physical label for every edge pixel."""
# Importing torchvision (which lightning and torchmetrics pull in) after MuJoCo has created an
# OSMesa context in the same process segfaults on this stack (mujoco 4.0.1, torch 2.14.1,
# torchvision 0.29.1); importing it first is safe. Training may render a missing dataset in-process.
try:  # pragma: no cover - import-order guard only
    import torchvision as _torchvision  # noqa: F401
except ImportError:
    pass
