"""The controller API: exported ONNX edge classifiers + the folding-pattern action selector.

    ctl = Controller.from_config(cfg)            # or Controller(models={...}, method="own", policy=...)
    ctl.reset()
    decision = ctl.act(obs)                      # obs: depth, intrinsics, extrinsics,
                                                 #      gripper_poses, grippers_closed
    env.step(decision.action)                    # decision.action is None when it is done

It needs neither torch nor the simulator's internals, so the same object can drive a real robot.
OracleController feeds ground-truth edge labels into the same planner (scoring only)."""
from __future__ import annotations

import numpy as np

from edgenet.pipeline import z_ee_from

from .corners import label_edges
from .policy import Decision, FoldingPolicy

# the ONNX models each perception method needs
NEEDS = {"own": ("own",), "fused": ("local", "global"), "local": ("local",), "global": ("global",),
         "hough": ("hough_corner",)}
EDGE_METHODS = ("own", "fused", "local", "global")


def check_observation(obs: dict) -> dict:
    """Reject frames a planner must not act on, with an error naming the input."""
    if not isinstance(obs, dict):
        raise TypeError(f"observation must be a dict, got {type(obs).__name__}")
    need = ("depth", "intrinsics", "extrinsics", "gripper_poses", "grippers_closed")
    miss = [k for k in need if k not in obs]
    if miss:
        raise KeyError(f"observation lacks {miss}; expected keys {list(need)}")
    d = obs["depth"]
    if not isinstance(d, np.ndarray) or d.dtype.kind != "f":
        raise TypeError(f"depth must be a float numpy array in metres, got "
                        f"{type(d).__name__} {getattr(d, 'dtype', '')}")
    if d.ndim != 2 or min(d.shape) < 8:
        raise ValueError(f"depth must be a 2D (H, W) frame, got shape {d.shape}")
    if not np.isfinite(d).all():
        raise ValueError(f"depth holds {int((~np.isfinite(d)).sum())} NaN/inf pixels; missing pixels "
                         "must be 0, as the sensor reports them")
    if (d < 0).any():
        raise ValueError(f"depth holds negative values (min {float(d.min()):.3f} m)")
    if not (d > 0).any():
        raise ValueError("depth frame is empty (every pixel is 0 = missing)")
    for k, shape in (("intrinsics", (3, 3)), ("extrinsics", (4, 4)), ("gripper_poses", (2, 7))):
        a = np.asarray(obs[k])
        if a.dtype.kind not in "fiu":
            raise TypeError(f"{k} must be a numeric array, got dtype {a.dtype}")
        if a.shape != shape or not np.isfinite(a.astype(float)).all():
            raise ValueError(f"{k} must be a finite {shape} array, got shape {a.shape}")
    K = np.asarray(obs["intrinsics"], float)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"intrinsics: the focal lengths fx, fy must be > 0, got {K[0, 0]}, {K[1, 1]}")
    T = np.asarray(obs["extrinsics"], float)
    if not np.allclose(T[3], (0, 0, 0, 1), atol=1e-6) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-4):
        raise ValueError("extrinsics must be a rigid camera-to-world transform: an orthonormal rotation "
                         f"and a last row (0, 0, 0, 1); got last row {T[3].tolist()}")
    gc = np.asarray(obs["grippers_closed"]).reshape(-1)
    if gc.shape != (2,):
        raise ValueError(f"grippers_closed must hold 2 flags, got {gc.shape}")
    if "settled" in obs:
        st = np.asarray(obs["settled"]).reshape(-1)
        if st.shape != (1,) or st[0] not in (0, 1):
            raise ValueError(f"settled must be one flag, 1 (the cloth was at rest in the frame) or 0, got {st.tolist()}")
    if not gc.any():
        raise ValueError("neither gripper holds the cloth: the planner starts from the initial position, "
                         "the cloth hanging from gripper 0")
    return obs


def check_gamma(gamma) -> float:
    """The depth band's half-width (m): a silhouette needs a finite, positive one."""
    g = float(gamma)
    if not np.isfinite(g) or g <= 0:
        raise ValueError(f"gamma must be a finite depth band half-width > 0 (m), got {gamma!r}")
    return g


def state_model(models: dict, policy: dict, threads=None):
    """The learned corner-state classifier when policy.pattern is 'learned', else None."""
    pattern = policy.get("pattern", "geometric")
    if pattern == "geometric":
        return None
    if pattern != "learned":
        raise ValueError(f"policy.pattern must be 'geometric' or 'learned', got {pattern!r}")
    path = (models or {}).get("corner_state")
    if not path:
        raise ValueError("policy.pattern=learned needs models.corner_state=<train.py model=corner_state run>/model.onnx")
    from .statenet import CornerStateModel

    return CornerStateModel(path, threads=threads, tta=policy.get("state_tta"))


def locator_model(models: dict, policy: dict, threads=None):
    """The learned corner locator when policy.locator.states names patterns or
    policy.locator.override_p is set, with the learned pattern (the geometric one reads no learned
    state and ignores both); None (follow the hem, corners.locate) otherwise."""
    lc = policy.get("locator") or {}
    if policy.get("pattern", "geometric") == "geometric" or not (lc.get("states") or lc.get("override_p") is not None):
        return None
    from clothsim.states import STATE_NAMES

    bad = [s for s in lc["states"] if s not in ("real_corner", "forward_visible")]
    if bad:
        raise ValueError(f"policy.locator.states: the locator names a corner to grasp, for real_corner or "
                         f"forward_visible only; got {bad} (states: {list(STATE_NAMES)})")
    path = (models or {}).get("corner_locator")
    if not path:
        raise ValueError("policy.locator.states / override_p need models.corner_locator=<train.py "
                         "model=corner_locator run>/model.onnx (or policy.locator.states=[] and override_p=null "
                         "to follow the hem)")
    from .statenet import CornerLocatorModel

    return CornerLocatorModel(path, threads=threads)


class Controller:
    """ONNX perception (edgenet.runtime.OnnxPerception) -> FoldingPolicy."""

    def __init__(self, *, models: dict, method: str, policy: dict, beta: float, threshold: float,
                 threads: int | None = None):
        from edgenet.runtime import OnnxPerception

        if method not in EDGE_METHODS:
            raise ValueError(f"method must be one of {list(EDGE_METHODS)} (or use OracleController / "
                             f"HoughController), got {method!r}")
        lost = [f"models.{k}" for k in NEEDS[method] if not (models or {}).get(k)]
        if lost:
            raise ValueError(f"method {method!r} needs {lost} (the exported ONNX files)")
        kw = {("global_" if k == "global" else k): models[k] for k in NEEDS[method]}
        self.method = method
        self.perception = OnnxPerception(**kw, beta=beta, threshold=threshold, threads=threads)
        self.policy = FoldingPolicy(dict(policy), self.perception.pp.gamma, state_model(models, policy, threads),
                                    locator_model(models, policy, threads))

    @classmethod
    def from_config(cls, cfg, method: str | None = None) -> "Controller":
        from omegaconf import OmegaConf

        c = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else cfg
        return cls(models=c["models"], method=method or c["policy"]["method"], policy=c["policy"],
                   beta=c["beta"], threshold=c["threshold"], threads=c.get("threads"))

    def reset(self) -> None:
        self.policy.reset()

    def edges(self, obs, **_):
        r = self.perception.predict(obs["depth"], z_ee_from(obs["extrinsics"], obs["gripper_poses"][self.policy.holder]),
                                    self.method)
        return r.rows, r.cols, r.prob

    def act(self, obs: dict, **kw) -> Decision:
        check_observation(obs)
        return self.policy.act(obs, self.edges(obs, **kw))


class OracleController(Controller):
    """ORACLE: the same planner fed the exact (mesh) edge labels of the frame instead of a
    classifier. act(obs, labels=info["oracle_labels"]); for telling perception errors apart from
    manipulation errors, never for a real robot."""

    method = "oracle"

    def __init__(self, *, policy: dict, gamma: float, models: dict | None = None, threads: int | None = None):
        check_gamma(gamma)
        self.perception = None
        self.policy = FoldingPolicy(dict(policy), gamma, state_model(models, policy, threads),
                                    locator_model(models, policy, threads))

    @classmethod
    def from_config(cls, cfg, method=None) -> "OracleController":
        from omegaconf import OmegaConf

        c = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else cfg
        return cls(policy=c["policy"], gamma=c["world"]["labels"]["gamma"], models=c.get("models"),
                   threads=c.get("threads"))

    def edges(self, obs, labels=None):
        if labels is None:
            raise ValueError("OracleController.act needs labels= (the Env's info['oracle_labels'], from "
                             "TowelEnv(oracle_labels=True))")
        labels = np.asarray(labels)
        if labels.shape != obs["depth"].shape:
            raise ValueError(f"labels shape {labels.shape} differs from the depth frame's {obs['depth'].shape}")
        if labels.dtype.kind not in "iu" or labels.size and (labels.min() < 0 or labels.max() > 2):
            raise ValueError(f"labels must be integer codes 0 (no edge), 1 (physical), 2 (non-physical), "
                             f"got dtype {labels.dtype}" + (f", values {labels.min()}..{labels.max()}" if labels.size else ""))
        return label_edges(labels)


class HoughController(Controller):
    """Seed 000's planner (unfolding.hough.HoughPolicy) over a Hough forest that finds the lateral
    corner (forests.towel.HoughCorner, written by train.py model=hough_corner)."""

    method = "hough"

    def __init__(self, *, model, policy: dict, gamma: float):
        check_gamma(gamma)
        from forests.towel import HoughCorner

        from .hough import HoughPolicy

        self.perception = None
        self.policy = HoughPolicy(dict(policy), gamma, HoughCorner.load(model))

    @classmethod
    def from_config(cls, cfg, method=None) -> "HoughController":
        from omegaconf import OmegaConf

        c = OmegaConf.to_container(cfg, resolve=True) if not isinstance(cfg, dict) else cfg
        path = c["models"].get("hough_corner")
        if not path:
            raise ValueError("method 'hough' needs models.hough_corner=<train.py model=hough_corner run>/model.npz")
        return cls(model=path, policy=c["policy"], gamma=c["world"]["labels"]["gamma"])

    def edges(self, obs, **_):
        return None
