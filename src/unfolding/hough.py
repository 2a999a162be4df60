"""Seed 000's way to the corner, as an alternative planner: a Hough forest (forests.towel.
HoughCorner) looks for the lateral real corner itself; when it sees it, the free hand grasps it,
otherwise the presenting hand turns the towel by a small angle and looks again; after a full turn
without a grasp the process restarts by regrasping the lowest point (seed 000 §IV-V).

Spread, Unfold, the check after it and the restart are the folding planner's (policy.py), so the
two planners differ only in how they find the corner. Without edge classes the check after Unfold
uses the silhouette's shape alone (fill and overhang)."""
from __future__ import annotations

import numpy as np

from .corners import silhouette
from .policy import Decision, FoldingPolicy, _action

SIDES = ("left", "right")


class HoughPolicy(FoldingPolicy):
    def __init__(self, cfg: dict, gamma: float, model):
        self.model = model
        super().__init__(cfg, gamma)

    def reset(self) -> None:
        super().reset()
        self.turned = 0.0        # degrees turned since the last grasp or restart

    def _analyse(self, obs, edges, z_ee: float, n_path: int) -> Decision:
        h, g = self.cfg["hough"], self.cfg["grasp"]
        H, F = self.holder, self.free
        mask = silhouette(obs["depth"], z_ee, self.gamma, int(self.cfg["corners"]["close_px"]))
        if mask.sum() < self.cfg["corners"]["min_cloth_px"]:
            return Decision(_action("shake", H, n_path), "shake", "analyse", note="no cloth in the depth band")
        pred = {s: self.model.predict(obs["depth"], z_ee, s) for s in SIDES}
        # the more confident side; the side whose grasp just failed to unfold only when the other
        # is not seen either
        thr = float(h["visible_threshold"])
        side = max(SIDES, key=lambda s: (pred[s][0] >= thr, s != self.avoid_side, pred[s][0]))
        p, (r, c) = pred[side][0], pred[side][1]
        note = f"Hough forest: {side} corner P(visible) {p:.2f} (left {pred['left'][0]:.2f}, right {pred['right'][0]:.2f})"
        if self.misses >= int(g["max_misses"]) or self.turned + float(h["rotate_deg"]) > float(h["max_turn_deg"]):
            self.misses, self.turned = 0, 0.0
            return self._regrasp_start(obs, {"mask": mask}, n_path, note + "; restart: regrasp the lowest point")
        if p >= thr:
            px = self.inward((int(round(c)), int(round(r))), mask, int(g["inward_px"]) * (1 + self.misses))
            self.acted_side, self.turned = side, 0.0
            self.phase = "grasp_check"
            return Decision(_action("grasp", F, n_path, target=self.to_world(px, obs, mask)), "grasp", "analyse",
                            None, side, [px], note)
        self.turned += float(h["rotate_deg"])
        return Decision(_action("rotate", H, n_path, angle=np.radians(float(h["rotate_deg"]))), "rotate", "analyse",
                        None, side, [], note + ": not visible, turn")

    def _regrasp(self, obs, closed, n_path):
        self.turned = 0.0
        return super()._regrasp(obs, closed, n_path)
