"""Stored dataset views read as the planner reads a frame, for the offline scripts: the evaluate
config's corner settings and gamma, the own edge model's edges (or the exact mesh labels), and
corners.analyse with the presenting hand's pixel. One place, so that every script scores what the
closed loop would see, and a change to the planner's reading reaches them all."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from clothsim.dataset import held_pixel

from .corners import analyse, label_edges

EDGE_SOURCES = ("own", "exact")


def exact_edges(configuration: dict, view: int):
    """(rows, cols, P(physical)) of a stored view's exact mesh edge labels (P is 0 or 1)."""
    return label_edges(configuration["labels_exact"][view])


class View(NamedTuple):
    """One read view; unpacked, the arguments of CornerStateModel.probabilities and
    CornerLocatorModel.locations."""
    depth: np.ndarray
    z_ee: float
    rows: np.ndarray
    cols: np.ndarray
    prob: np.ndarray
    analysis: dict

    @property
    def edges(self):
        return self.rows, self.cols, self.prob


class ViewReader:
    """The evaluate config (with `overrides`, or `cfg`: one already composed, as plain containers)
    and, with `own`, the own edge model's ONNX."""

    def __init__(self, own: str | None = None, overrides=(), cfg: dict | None = None):
        if cfg is None:
            from omegaconf import OmegaConf

            from clothsim.configs import compose

            cfg = OmegaConf.to_container(compose("evaluate", list(overrides)), resolve=True)
        self.cfg = cfg
        self.ccfg = self.cfg["policy"]["corners"]
        self.gamma = float(self.cfg["world"]["labels"]["gamma"])
        self.perc = None
        if own:
            self.load_own(own)

    def load_own(self, own: str) -> None:
        """Read edges with this own-model ONNX from now on (e.g. the config's models.own, loaded
        only when a script finds it has views to read)."""
        from edgenet.runtime import OnnxPerception

        self.perc = OnnxPerception(own=own, beta=self.cfg["beta"], threshold=self.cfg["threshold"])

    def edges(self, configuration: dict, view: int, source: str = "own"):
        """(rows, cols, P(physical)) of one view: the own model's on its depth, or the exact labels."""
        if source == "exact":
            return exact_edges(configuration, view)
        if source != "own":
            raise ValueError(f"edge source must be one of {EDGE_SOURCES}, got {source!r}")
        if self.perc is None:
            raise ValueError("edge source 'own' needs the own edge model: ViewReader(own=<its ONNX>)")
        r = self.perc.predict(configuration["depth"][view], float(configuration["z_ee"][view]), "own")
        return r.rows, r.cols, r.prob

    def analyse(self, configuration: dict, view: int, edges):
        """corners.analyse of one view with the given edges and the presenting hand's pixel."""
        c = configuration
        return analyse(c["depth"][view], float(c["z_ee"][view]), self.gamma, *edges, self.ccfg,
                       held_px=held_pixel(c, view))

    def read(self, configuration: dict, view: int, source: str = "own") -> View:
        """One view's depth, Z_EE, edges and analysis."""
        e = self.edges(configuration, view, source)
        return View(configuration["depth"][view], float(configuration["z_ee"][view]), *e,
                    self.analyse(configuration, view, e))
