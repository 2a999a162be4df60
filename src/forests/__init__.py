"""Random decision forests of seed 000's depth and curvature pixel tests.

channels (C1 bilateral depth, C2 mean curvature), pixeltests (the three tests, bbox / pixel
offset modes), tree + forest (numba training with parallel candidate tests, flat arrays,
inference), hough (Hough forests: visibility + point), io (safe versioned files), towel (the
towel models forest_edges and hough_corner) and training (the recipe behind train.py).

Imports only clothsim (datasets); never edgenet or unfolding.
"""
from .forest import Forest
from .hough import HoughForest
from .io import load_model, save_model

__all__ = ["Forest", "HoughForest", "load_model", "save_model"]
