"""Two grippers that move in simulated time; every action ends with a settle.

Grasping re-points a gripper's pool of `connect` equalities at the vertex bodies near the target;
the anchors are the vertices' current offsets in the gripper frame, so the patch moves and turns
rigidly with the gripper (a single vertex could not pass torque for Rotate).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from .scene import ClothScene


class ActionError(ValueError):
    """An action's arguments are invalid (wrong arm, target out of reach, nothing held...)."""


@dataclass
class ActionResult:
    action: str
    ok: bool
    message: str = ""
    settled: bool = True
    sim_time: float = 0.0
    held: list = field(default_factory=list)


SLIDES = ("nearest", "hem")   # world.robot.slide: how Follow-Edge's sliding pinch picks the cloth


def _quat_z(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


class Robot:
    def __init__(self, scene: ClothScene, cfg: dict):
        self.scene = scene
        self.cfg = cfg
        self.held: list[np.ndarray] = [np.zeros(0, int), np.zeros(0, int)]
        if cfg.get("slide", "nearest") not in SLIDES:
            raise ValueError(f"world.robot.slide must be one of {SLIDES}, got {cfg.get('slide')!r}")
        chase = cfg.get("chase")
        if not (isinstance(chase, dict) and all(isinstance(chase.get(k), (int, float)) and chase[k] > 0
                                                for k in ("time", "tol"))):
            raise ValueError(f"world.robot.chase must be {{time: s > 0, tol: m > 0}}, got {chase!r}")
        # Scripted procedures (the initial position) chain moves and settle once at the end.
        self.settle_after = True

    # --- poses ---------------------------------------------------------------------------------
    def pos(self, arm: int) -> np.ndarray:
        return self.scene.data.mocap_pos[self.scene.gripper_mocap[arm]].copy()

    def quat(self, arm: int) -> np.ndarray:
        return self.scene.data.mocap_quat[self.scene.gripper_mocap[arm]].copy()

    def poses(self) -> np.ndarray:
        """(2, 7): position and quaternion (w, x, y, z) of each gripper in the world frame."""
        return np.stack([np.concatenate([self.pos(a), self.quat(a)]) for a in (0, 1)]).astype(np.float32)

    def holding(self, arm: int) -> bool:
        return len(self.held[arm]) > 0

    def _check_arm(self, arm) -> int:
        if arm not in (0, 1):
            raise ActionError(f"arm must be 0 or 1, got {arm!r}")
        return int(arm)

    def _check_target(self, target, name="target") -> np.ndarray:
        t = np.asarray(target, dtype=float).reshape(-1)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise ActionError(f"{name} must be a finite world-frame 3D point, got {target!r}")
        reach = self.cfg["reach"]
        if reach["enabled"] and np.linalg.norm(t - np.asarray(reach["center"])) > reach["radius"]:
            raise ActionError(f"{name} {t.round(3).tolist()} is out of reach "
                              f"(>{reach['radius']} m from {list(reach['center'])})")
        return t

    # --- low level -----------------------------------------------------------------------------
    def _attach(self, arm: int, verts: np.ndarray) -> None:
        sc = self.scene
        m, d = sc.model, sc.data
        gp, gq = self.pos(arm), self.quat(arm)
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, gq)
        for k, eq in enumerate(sc.eq_ids[arm]):
            if k < len(verts):
                local = np.zeros(3)
                mujoco.mju_rotVecQuat(local, sc.verts[verts[k]] - gp, inv)
                m.eq_obj2id[eq] = sc.vert_body[verts[k]]
                m.eq_data[eq, 0:3] = local
                m.eq_data[eq, 3:6] = 0.0
                d.eq_active[eq] = 1
            else:
                d.eq_active[eq] = 0
        self.held[arm] = np.asarray(verts, int)

    def _detach(self, arm: int) -> None:
        for eq in self.scene.eq_ids[arm]:
            self.scene.data.eq_active[eq] = 0
        self.held[arm] = np.zeros(0, int)

    def _pick_vertices(self, point: np.ndarray) -> np.ndarray:
        v = self.scene.verts
        dist = np.linalg.norm(v - point, axis=1)
        near = int(np.argmin(dist))
        if dist[near] > self.cfg["grasp_radius"]:
            return np.zeros(0, int)
        return self._patch(near)

    def _patch(self, near: int, keep_arm: int | None = None) -> np.ndarray:
        """The vertices a pinch centred on vertex `near` holds (keep_arm: that arm's own held
        vertices may stay in it, as a pinch that slides on)."""
        v = self.scene.verts
        # the patch: vertices close to the nearest one, nearest first; others' held vertices excluded.
        # one_layer: only the nearest vertex's own piece of cloth (close in the flat sheet too): the
        # jaws open 8 mm, so they cannot also pinch a layer that hangs a couple of cm behind it
        taken = set(np.concatenate([h for a, h in enumerate(self.held) if a != keep_arm]).tolist())
        r = float(self.cfg["patch_radius"])
        dn = np.linalg.norm(v - v[near], axis=1)
        if self.cfg["patch_one_layer"]:
            uv = self.scene.uv
            dn = np.where(np.linalg.norm(uv - uv[near], axis=1) <= r, dn, np.inf)
        order = [i for i in np.argsort(dn) if dn[i] <= r and i not in taken]
        return np.asarray(order[: int(self.cfg["patch_max"])], int)

    def _slide_on_hem(self, arm: int) -> np.ndarray:
        """(slide: hem) the patch a sliding pinch holds after the hand moved: fingers closed on the
        hem keep it between them, so the hem slides through them (both ways along the border, to
        the border vertex nearest the hand) and never leaves them for the sheet beside it. A
        pinch that holds no border vertex re-pinches the cloth nearest the hand, as slide: nearest."""
        sc, p = self.scene, self.pos(arm)
        at = {int(b): k for k, b in enumerate(sc.border)}
        on = [int(h) for h in self.held[arm] if int(h) in at]
        if not on:
            return self._pick_vertices(p)
        border, n = sc.border, len(sc.border)
        dist = lambda k: float(np.linalg.norm(sc.verts[border[k % n]] - p))
        k = at[min(on, key=lambda h: float(np.linalg.norm(sc.verts[h] - p)))]
        while True:
            step = min((k - 1, k + 1), key=dist)
            if dist(step) >= dist(k):
                break
            k = step % n
        return self._patch(int(border[k]), keep_arm=arm)

    def _move_mocap(self, arm: int, target: np.ndarray, speed: float) -> None:
        sc = self.scene
        mid = sc.gripper_mocap[arm]
        start = sc.data.mocap_pos[mid].copy()
        dist = float(np.linalg.norm(target - start))
        n = max(1, int(np.ceil(dist / (speed * sc.dt))))
        for k in range(1, n + 1):
            sc.data.mocap_pos[mid] = start + (k / n) * (target - start)
            sc.step()
            if k % 100 == 0:
                sc.check()

    def _speed(self, arm: int) -> float:
        return self.cfg["speed"] if self.holding(arm) or self.holding(1 - arm) else self.cfg["free_speed"]

    def _result(self, name, ok=True, msg="") -> ActionResult:
        settled, t = self.scene.settle() if self.settle_after else (False, 0.0)
        return ActionResult(name, ok, msg, settled, t, [h.tolist() for h in self.held])

    # --- actions -------------------------------------------------------------------------------
    def grasp(self, arm: int, target) -> ActionResult:
        """Move the gripper to target and close it on the cloth within grasp_radius."""
        arm, target = self._check_arm(arm), self._check_target(target)
        if self.holding(arm):
            return ActionResult("grasp", False, f"gripper {arm} already holds the cloth",
                                held=[h.tolist() for h in self.held])
        self._move_mocap(arm, target, self._speed(arm))
        verts = self._pick_vertices(target)
        if len(verts) == 0:
            d = float(np.linalg.norm(self.scene.verts - target, axis=1).min())
            return self._result("grasp", False, f"no cloth within {self.cfg['grasp_radius']} m of the target "
                                                 f"(nearest vertex {d:.3f} m away)")
        self._attach(arm, verts)
        return self._result("grasp", True, f"holding {len(verts)} vertices")

    def grasp_vertex(self, arm: int, vertex: int) -> ActionResult:
        """Scripted procedures only (they know the mesh): chase a vertex as it swings, then grasp."""
        arm = self._check_arm(arm)
        sc = self.scene
        mid = sc.gripper_mocap[arm]
        step = self._speed(arm) * sc.dt
        chase = self.cfg["chase"]
        for k in range(int(chase["time"] / sc.dt)):
            gap = sc.verts[vertex] - sc.data.mocap_pos[mid]
            dist = float(np.linalg.norm(gap))
            if dist < chase["tol"]:
                break
            sc.data.mocap_pos[mid] += gap * min(1.0, step / dist)
            sc.step()
            if k % 100 == 0:
                sc.check()
        return self.grasp(arm, sc.verts[vertex].copy())

    def release(self, arm: int) -> ActionResult:
        arm = self._check_arm(arm)
        was = self.holding(arm)
        self._detach(arm)
        return self._result("release", was, "" if was else f"gripper {arm} held nothing")

    def wait(self) -> ActionResult:
        """Nothing moves: the cloth is given another settle (world.settle) to come to rest, as a
        robot waits until its camera sees the towel still before it grasps."""
        return self._result("wait")

    def move(self, arm: int, path) -> ActionResult:
        """Move the gripper through the waypoints of path (K x 3, world frame)."""
        arm = self._check_arm(arm)
        pts = np.asarray(path, float).reshape(-1, 3)
        for p in pts:
            self._move_mocap(arm, self._check_target(p, "path point"), self._speed(arm))
        return self._result("move")

    def rotate(self, arm: int, angle: float) -> ActionResult:
        """Turn the gripper (and the cloth it holds) about the vertical axis by angle (radians)."""
        arm = self._check_arm(arm)
        angle = float(angle)
        if not np.isfinite(angle):
            raise ActionError(f"angle must be finite, got {angle}")
        sc = self.scene
        mid = sc.gripper_mocap[arm]
        q0 = sc.data.mocap_quat[mid].copy()
        n = max(1, int(np.ceil(abs(np.degrees(angle)) / (self.cfg["rotate_speed"] * sc.dt))))
        for k in range(1, n + 1):
            q = np.zeros(4)
            mujoco.mju_mulQuat(q, _quat_z(angle * k / n), q0)
            sc.data.mocap_quat[mid] = q
            sc.step()
            if k % 100 == 0:
                sc.check()
        return self._result("rotate", self.holding(arm), "" if self.holding(arm) else f"gripper {arm} holds nothing")

    def shake(self, arm: int) -> ActionResult:
        """Vertical shake of the holding gripper so that gravity spreads the cloth."""
        arm = self._check_arm(arm)
        sc, s = self.scene, self.cfg["shake"]
        mid = sc.gripper_mocap[arm]
        p0 = sc.data.mocap_pos[mid].copy()
        n = int(round(s["cycles"] / s["frequency"] / sc.dt))
        for k in range(1, n + 1):
            t = k * sc.dt
            sc.data.mocap_pos[mid] = p0 + np.array([0, 0, s["amplitude"] * np.sin(2 * np.pi * s["frequency"] * t)])
            sc.step()
            if k % 100 == 0:
                sc.check()
        sc.data.mocap_pos[mid] = p0
        return self._result("shake", self.holding(arm), "" if self.holding(arm) else f"gripper {arm} holds nothing")

    def follow_edge(self, arm: int, path) -> ActionResult:
        """Pinch the cloth at path[0] and slide the pinch along path (a sliding grasp).

        The slide is modelled by re-pinching every slide_step metres, so the fingers travel along
        the edge instead of dragging one point of it: slide nearest re-pinches the cloth nearest the
        gripper, slide hem moves the pinch along the hem it holds (_slide_on_hem)."""
        arm = self._check_arm(arm)
        pts = np.asarray(path, float).reshape(-1, 3)
        if len(pts) < 2:
            raise ActionError(f"follow_edge needs a path of >= 2 points, got {len(pts)}")
        pts = np.stack([self._check_target(p, "path point") for p in pts])
        first = self.grasp(arm, pts[0]) if not self.holding(arm) else None
        if first is not None and not first.ok:
            return ActionResult("follow_edge", False, "could not pinch the edge: " + first.message,
                                held=[h.tolist() for h in self.held])
        step = float(self.cfg["slide_step"])
        for a, b in zip(pts[:-1], pts[1:]):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
            for k in range(1, n + 1):
                self._move_mocap(arm, a + (b - a) * k / n, self.cfg["speed"])
                verts = self._slide_on_hem(arm) if self.cfg.get("slide", "nearest") == "hem" \
                    else self._pick_vertices(self.pos(arm))
                if len(verts):
                    self._attach(arm, verts)
        return self._result("follow_edge", self.holding(arm))

    def unfold(self) -> ActionResult:
        """With both grippers holding, pull them apart horizontally to spread the cloth."""
        if not (self.holding(0) and self.holding(1)):
            return ActionResult("unfold", False, "unfold needs both grippers holding the cloth",
                                held=[h.tolist() for h in self.held])
        sc = self.scene
        uv0, uv1 = sc.uv[self.held[0]].mean(0), sc.uv[self.held[1]].mean(0)
        rest = float(np.linalg.norm(uv0 - uv1))
        p0, p1 = self.pos(0), self.pos(1)
        mid = (p0 + p1) / 2
        mid[2] = max(p0[2], p1[2])
        d = p1 - p0
        d[2] = 0
        if np.linalg.norm(d) < 1e-6:
            d = np.array([1.0, 0, 0])
        d /= np.linalg.norm(d)
        half = 0.5 * self.cfg["unfold_spread"] * rest
        t0, t1 = mid - d * half, mid + d * half
        # both grippers move together
        n = max(1, int(np.ceil(max(np.linalg.norm(t0 - p0), np.linalg.norm(t1 - p1)) / (self.cfg["speed"] * sc.dt))))
        for k in range(1, n + 1):
            a = k / n
            sc.data.mocap_pos[sc.gripper_mocap[0]] = p0 + a * (t0 - p0)
            sc.data.mocap_pos[sc.gripper_mocap[1]] = p1 + a * (t1 - p1)
            sc.step()
            if k % 100 == 0:
                sc.check()
        return self._result("unfold")
