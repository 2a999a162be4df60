"""A Gymnasium Env around the simulated robot: the observation is what a real robot has."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .scene import SimulationError
from .world import FREE, World

ACTIONS = ("grasp", "release", "move", "rotate", "shake", "follow_edge", "unfold", "wait")


class TowelEnv(gym.Env):
    """reset(seed) performs the initial position (seeds 003/000): the towel hangs from a corner in
    gripper 0. step(action) runs one high-level action to its settle.

    Observation: depth (H, W) float32 metres with 0 = missing (noisy, as the sensor reports it),
    intrinsics (3, 3), extrinsics (4, 4) camera-to-world, gripper_poses (2, 7) position +
    quaternion (w, x, y, z) in the world (robot) frame, grippers_closed (2,), settled (1,): 1 when
    the cloth had come to rest before the frame was taken, 0 when world.settle's max_time ran out
    with it still moving (a robot watching its camera stream knows this; "wait" gives it longer).
    Action: a dict with type (index into ACTIONS), arm (0/1), target (3,) world point for grasp,
    path (path_points, 3) world waypoints for move / follow_edge, angle (1,) radians for rotate;
    wait moves nothing and settles again.
    The reward is 0: scoring uses the ground truth in info["ground_truth"], never the policy.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, cfg=None, overrides: list[str] | None = None, render_mode: str | None = None,
                 oracle_labels: bool = False):
        from omegaconf import DictConfig, OmegaConf

        from .configs import compose
        from .params import cloth_params

        if cfg is None:
            cfg = compose("generate", overrides or [])
        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)
        self.cfg = cfg
        self.cloth = cloth_params(cfg["cloth"])
        self.render_mode = render_mode
        e, cam = cfg["world"]["env"], cfg["camera"]
        H, W = int(cam["height"]), int(cam["width"])
        lo, hi = (np.asarray(b, np.float32) for b in e["workspace"])
        K = int(e["path_points"])
        self.observation_space = spaces.Dict({
            "depth": spaces.Box(0.0, float(cam["max_range"]), (H, W), np.float32),
            "intrinsics": spaces.Box(-np.inf, np.inf, (3, 3), np.float32),
            "extrinsics": spaces.Box(-np.inf, np.inf, (4, 4), np.float32),
            "gripper_poses": spaces.Box(-np.inf, np.inf, (2, 7), np.float32),
            "grippers_closed": spaces.MultiBinary(2),
            "settled": spaces.MultiBinary(1),
        })
        self.action_space = spaces.Dict({
            "type": spaces.Discrete(len(ACTIONS)),
            "arm": spaces.Discrete(2),
            "target": spaces.Box(lo, hi, (3,), np.float32),
            "path": spaces.Box(np.tile(lo, (K, 1)), np.tile(hi, (K, 1)), (K, 3), np.float32),
            "angle": spaces.Box(-np.pi, np.pi, (1,), np.float32),
        })
        self.world: World | None = None
        self.steps = 0
        # ORACLE mode only: info["oracle_labels"] holds the exact (mesh) edge labels of the frame
        # just observed, for a planner that is scored with perfect perception. Never in the obs.
        self.oracle_labels = bool(oracle_labels)
        self._labels = None

    # --- helpers -------------------------------------------------------------------------------
    def _obs(self) -> dict:
        f = self.world.render(self.world.view_pose(0.0), self.np_random, with_labels=self.oracle_labels)
        self._labels = f.get("labels_exact")
        return {"depth": f["depth"], "intrinsics": f["intrinsics"], "extrinsics": f["extrinsics"],
                "gripper_poses": f["gripper_poses"],
                "grippers_closed": np.array([self.world.robot.holding(a) for a in (0, 1)], np.int8),
                "settled": np.array([self.world.scene.settled], np.int8)}

    def ground_truth(self) -> dict:
        """For scoring only: lateral states, corner pixels and visibility, held vertices."""
        w = self.world
        gt = w.ground_truth(w.view_pose(0.0))
        gt["held"] = [h.tolist() for h in w.robot.held]
        gt["vertices"] = w.scene.verts.copy()
        gt["corners"] = w.scene.corners.tolist()
        gt["outcome"] = self.outcome()
        return gt

    def outcome(self) -> dict:
        """Scoring only: which corners the grippers hold, projected coverage, unfolded or not."""
        from .scoring import outcome

        w = self.world
        return outcome(w.scene, w.robot.held, w.view_pose(0.0), self.cfg["world"]["success"])

    def _with_labels(self, info: dict) -> dict:
        if self.oracle_labels:
            info["oracle_labels"] = self._labels
        return info

    # --- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.world is not None:
            self.world.close()
        self.world = World(self.cloth, self.cfg["world"], self.cfg["camera"])
        info = dict(self.world.initial_position(self.np_random))
        if self.cfg["world"]["env"]["shape_change"]:
            info["shape_change"] = self.world.shape_change(self.np_random)
        info["settled"] = bool(self.world.scene.settled)    # the last settle's, as obs["settled"]
        self.steps = 0
        info["ground_truth"] = self.ground_truth()
        obs = self._obs()
        return obs, self._with_labels(info)

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        kind = int(np.asarray(action["type"]).item())
        if not 0 <= kind < len(ACTIONS):
            raise ValueError(f"action type must be in 0..{len(ACTIONS) - 1} {ACTIONS}, got {kind}")
        arm = int(np.asarray(action.get("arm", FREE)).item())
        rb = self.world.robot
        name = ACTIONS[kind]
        terminated, error = False, None
        try:
            if name == "grasp":
                res = rb.grasp(arm, action["target"])
            elif name == "release":
                res = rb.release(arm)
            elif name == "move":
                res = rb.move(arm, action["path"])
            elif name == "rotate":
                res = rb.rotate(arm, float(np.asarray(action["angle"]).reshape(-1)[0]))
            elif name == "shake":
                res = rb.shake(arm)
            elif name == "follow_edge":
                res = rb.follow_edge(arm, action["path"])
            elif name == "wait":
                res = rb.wait()
            else:
                res = rb.unfold()
            if not (rb.holding(0) or rb.holding(1)):
                # nothing holds the towel: it falls; the episode is over
                self.world.scene.step(int(0.5 / self.world.scene.dt))
                terminated = True
        except SimulationError as e:
            terminated, error, res = True, str(e), None
        self.steps += 1
        truncated = self.steps >= int(self.cfg["world"]["env"]["max_steps"]) and not terminated
        info = {"action": name, "ok": bool(res.ok) if res else False, "message": res.message if res else error,
                "settled": bool(res.settled) if res else False, "error": error}
        if not error:
            info["ground_truth"] = self.ground_truth()
        obs = self._obs()
        return obs, 0.0, terminated, truncated, self._with_labels(info)

    def render(self):
        if self.world is None:
            return None
        w = self.world
        w.camera.set_pose(w.view_pose(0.0), w.scene.data)
        return w.camera.render_rgb(w.scene.data)

    def close(self):
        if self.world is not None:
            self.world.close()
            self.world = None
