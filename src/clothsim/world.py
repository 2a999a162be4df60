"""The world: scene + robot + camera, the initial-position procedure, observations and labels."""
from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from . import labels as L
from .camera import Camera, apply_noise, orbit_pose
from .edges import edge_set
from .params import ClothParams
from .robot import Robot
from .scene import TEX_SIZE, ClothScene, SimulationError
from .states import held_corner, lateral_states

HOLDER, FREE = 0, 1  # the arm that presents the cloth, and the one that manipulates it


class World:
    """One simulated cell. Build it, `initial_position(rng)`, then observe / act. Close it."""

    def __init__(self, cloth: ClothParams, world_cfg, cam_cfg):
        jitter = world_cfg["initial_position"].get("drop_jitter")
        if not isinstance(jitter, (int, float)) or jitter < 0:
            raise ValueError(f"world.initial_position.drop_jitter must be a distance >= 0 (m), got {jitter!r}")
        self.cloth, self.cfg, self.cam_cfg = cloth, world_cfg, cam_cfg
        self.scene = ClothScene(cloth, world_cfg)
        self.robot = Robot(self.scene, world_cfg["robot"])
        lab = world_cfg["labels"]
        self.scene.model.tex_data[:] = L.hem_texture(TEX_SIZE, lab["paint_width"], cloth.width,
                                                     cloth.height, lab).ravel()
        self.camera = Camera(self.scene.model, cam_cfg)
        self.info: dict = {}

    def close(self):
        self.camera.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @contextmanager
    def _scripted(self):
        self.robot.settle_after = False
        try:
            yield
        finally:
            self.robot.settle_after = True

    # --- the initial position (seeds 003 and 000) ----------------------------------------------
    def crumple(self, rng: np.random.Generator) -> None:
        """A randomly bumped, turned flat sheet dropped on the table."""
        ip, sc = self.cfg["initial_position"], self.scene
        uv = sc.uv - sc.uv.mean(0)
        th = rng.uniform(0, 2 * np.pi)
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        xy = uv @ R.T + rng.uniform(-ip["drop_jitter"], ip["drop_jitter"], 2)
        z = np.zeros(len(uv))
        for _ in range(int(ip["bump_waves"])):
            k = rng.normal(size=2)
            k *= rng.uniform(*ip["bump_wavenumber"]) / np.linalg.norm(k)
            z += np.sin(uv @ k + rng.uniform(0, 2 * np.pi))
        z = self.cfg["table"]["height"] + ip["drop_height"] + ip["bump_amplitude"] * (z - z.min()) / (np.ptp(z) + 1e-9)
        sc.set_vertex_positions(np.column_stack([xy, z]))
        sc.step(int(round(ip["drop_time"] / sc.dt)))
        sc.check()

    def initial_position(self, rng: np.random.Generator) -> dict:
        """Crumple, grasp a random point, lift, grasp the lowest point, release the first."""
        sc, rb, cfg = self.scene, self.robot, self.cfg
        hang = np.asarray(cfg["hang_point"], float)
        side = cfg["initial_position"]["regrasp_side"]
        if side != "random" and side not in (1, -1):
            raise ValueError(f"world.initial_position.regrasp_side must be 1, -1 or 'random', got {side!r}")
        self.crumple(rng)
        with self._scripted():
            first = int(rng.integers(sc.nvert))
            r = rb.grasp_vertex(FREE, first)
            if not r.ok:
                raise SimulationError("initial grasp failed: " + r.message)
            rb.move(FREE, [hang])
            sc.data.mocap_pos[sc.table_mocap] = [0, 0, -10]  # table out of the way
        sc.settle()
        with self._scripted():
            low = int(np.argmin(sc.verts[:, 2]))
            r = rb.grasp_vertex(HOLDER, low)
            if not r.ok:
                raise SimulationError("regrasp of the lowest point failed: " + r.message)
            # hold the towel spread between both hands before the first lets go, so that it
            # never hangs from the low point near the floor
            if side == "random":
                side = 1.0 if rng.random() < 0.5 else -1.0
            off = float(side) * cfg["initial_position"]["regrasp_offset"]
            rb.move(HOLDER, [hang + np.array([off, 0.0, 0.0])])
            rb.release(FREE)
            rb.move(FREE, [cfg["robot"]["home"][FREE]])
            rb.move(HOLDER, [hang])
        settled, _ = sc.settle()
        ip = cfg["initial_position"]
        turn = 0.0
        if ip["face_camera"]:
            # present the sheet to the camera (seed 003 Fig. 8), up to a random residual turn
            verts = sc.verts.copy()
            _, _, vt = np.linalg.svd(verts - verts.mean(0), full_matrices=False)
            n = vt[2]
            view = self.view_pose(0.0)[:3, 2]
            a = np.arctan2(n[1], n[0]) - np.arctan2(-view[1], -view[0])
            a = (a + np.pi / 2) % np.pi - np.pi / 2          # the sheet has two faces
            turn = -a + np.radians(rng.uniform(-1, 1) * ip["face_jitter"])
            with self._scripted():
                rb.rotate(HOLDER, turn)
            settled, _ = sc.settle()
        self.info = {"first_grasp_vertex": first, "lowest_vertex": low, "settled": settled,
                     "regrasp_offset": off,
                     "present_turn_deg": float(np.degrees(turn))}
        return self.info

    def shape_change(self, rng: np.random.Generator) -> str:
        """Seed 003's operators reshaped the towel between rounds of images; here the free hand
        carries a lateral corner forward, backward or into a curl over the sheet, or folds one
        corner far across and the other over it ("cover": the first corner ends up hidden under
        the second flap, in front of the sheet), and lets go."""
        p = self.cfg["shape_change"]
        self.shape_info = {"mode": "none", "corners": []}
        if rng.random() >= p["probability"]:
            return "none"
        hc = held_corner(self.scene, self.robot.held[HOLDER], self.cfg["states"]["held_corner_tol"])
        if hc < 0:
            return "none"
        modes = list(p["modes"].keys())
        w = np.array([p["modes"][k] for k in modes], float)
        mode = modes[int(rng.choice(len(modes), p=w / w.sum()))]
        free = [(hc + 1) % 4, (hc + 3) % 4]
        first = free[int(rng.integers(2))]       # one of the two free corners, at random
        if mode == "cover":
            ok = self._fold_corner(first, "forward", rng.uniform(*p["cover_fraction"]), rng)
            self.scene.settle()
            # the second corner is laid just beyond where the first came to rest, in front of it,
            # so that its flap covers the first corner
            over = self.scene.verts[self.scene.corners[first]].copy()
            second = free[0] if first == free[1] else free[1]
            ok = ok and self._fold_corner(second, "forward", 0.0, rng, over=over)
            carried = [first, second]
        else:
            ok = self._fold_corner(first, mode, rng.uniform(*p["fold_fraction"]), rng)
            carried = [first]
        self.scene.settle()
        # which corners the hand carried, in order (for the corner-state tables' diagnostics)
        self.shape_info = {"mode": mode if ok else "none", "corners": carried}
        return mode if ok else "none"

    def _fold_corner(self, k: int, mode: str, fraction: float, rng: np.random.Generator,
                     over: np.ndarray | None = None) -> bool:
        """Carry corner k (0-3) `fraction` of the width across one face of the sheet (or to just
        beyond and in front of the point `over`), release."""
        p = self.cfg["shape_change"]
        sc, rb = self.scene, self.robot
        T = self.view_pose(0.0)
        eye = T[:3, 3]
        corner = sc.corners[k]
        c = sc.verts[corner].copy()
        axis = rb.pos(HOLDER)
        toward = eye - axis
        toward[2] = 0
        toward /= np.linalg.norm(toward)          # horizontal, from the sheet to the camera
        inward = np.array([axis[0] - c[0], axis[1] - c[1], 0.0])
        inward -= (inward @ toward) * toward
        inward /= np.linalg.norm(inward) + 1e-9   # horizontal, toward the hanging axis
        drop = np.array([0, 0, -rng.uniform(*p["drop"])])
        if over is not None:
            # land beyond `over` by cover_margin, at its height (a little lower), in front of it
            gap = over - c
            across = float(gap @ inward) + p["cover_margin"]
            drop = np.array([0, 0, gap[2] - p["cover_margin"] * 0.5])
            c = c + (gap @ toward) * toward      # level with `over` along the line of sight
        else:
            across = fraction * self.cloth.width
        side = -1.0 if mode == "backward" else 1.0
        front = c + side * toward * p["depth"]
        # fold the corner down and inward on one face of the sheet: gravity then keeps the flap
        # hanging folded instead of swinging it back open
        p1 = front + inward * across * 0.5 + drop * 0.5
        p2 = c + side * toward * p["gap"] + inward * across + drop
        path = [front, p1, p2]
        if mode == "curl":
            # push the corner back under its own flap (between flap and sheet): a forward fold
            # whose corner the flap hides
            p3 = p2 - side * toward * p["gap"] - inward * across * p["tuck"] - drop * p["tuck"]
            path.append(p3)
        with self._scripted():
            r = rb.grasp_vertex(FREE, int(corner))
            if not r.ok:
                return False
            rb.move(FREE, path)
            rb.release(FREE)
            rb.move(FREE, [self.cfg["robot"]["home"][FREE]])
        return True

    # --- observation and labels ----------------------------------------------------------------
    def view_pose(self, azimuth_offset_deg: float = 0.0) -> np.ndarray:
        """The calibrated camera (offset 0), or a view orbiting the vertical axis through the
        hang point, where the holding gripper presents the cloth. Fixed in the robot frame: it
        does not follow the grippers."""
        return orbit_pose(self.cam_cfg, np.asarray(self.cfg["hang_point"], float)[:2], azimuth_offset_deg)

    def face_shown(self) -> int:
        """+1 when the cloth's material +z face (u x v) is the one the calibrated camera sees,
        else -1: the two faces mirror the sheet, so the image's left and right swap with them."""
        sc = self.scene
        nx, ny = self.cloth.grid
        P = sc.verts[sc.index]                       # (nx, ny, 3) in grid order
        n = np.cross(P[1:, :-1] - P[:-1, :-1], P[:-1, 1:] - P[:-1, :-1]).sum((0, 1))
        eye = self.view_pose(0.0)[:3, 3]
        return 1 if float(n @ (eye - sc.verts.mean(0))) > 0 else -1

    def holder(self) -> int:
        """The arm that presents the cloth: HOLDER, unless only the other arm holds it (after a
        planner's regrasp the hands swap roles)."""
        rb = self.robot
        return FREE if rb.holding(FREE) and not rb.holding(HOLDER) else HOLDER

    def z_ee(self, T_wc: np.ndarray) -> float:
        """Depth of the holding gripper in the camera frame (centre of seed 003's depth filter)."""
        return float((self.robot.pos(self.holder()) - T_wc[:3, 3]) @ T_wc[:3, 2])

    def ground_truth(self, T_wc: np.ndarray, depth_true: np.ndarray | None = None) -> dict:
        """Scoring only: lateral-point states, corner pixels and visibility from pose T_wc."""
        if depth_true is None:
            self.camera.set_pose(T_wc, self.scene.data)
            depth_true = self.camera.render_depth(self.scene.data)
        return lateral_states(self.scene, self.robot.held[self.holder()], self.camera.K, T_wc, depth_true,
                              self.cfg["states"])

    def render(self, T_wc: np.ndarray, rng: np.random.Generator, with_labels: bool = True) -> dict:
        """Depth frame (noisy, as the sensor reports it) and, for datasets, labels and ground truth."""
        cam, sc = self.camera, self.scene
        cam.set_pose(T_wc, sc.data)
        true = cam.render_depth(sc.data)
        depth = apply_noise(true, rng, self.cam_cfg)
        out = {"depth": depth, "intrinsics": cam.K.astype(np.float32), "extrinsics": T_wc.astype(np.float32),
               "gripper_poses": self.robot.poses()}
        if not with_labels:
            return out
        lab = self.cfg["labels"]
        z_ee = self.z_ee(T_wc)
        vd = edge_set(depth, z_ee, lab["gamma"], lab["canny"]["low"], lab["canny"]["high"], lab["canny"]["aperture"])
        rgb = cam.render_rgb(sc.data)
        phys, paint = L.painted_labels(vd, rgb, lab)
        exact = L.exact_labels(vd, sc.verts, sc.border, cam.K, T_wc, true, lab, self.cfg["states"]["visibility_tol"])
        gt = self.ground_truth(T_wc, true)
        out.update(depth_true=true, rgb=rgb, paint=paint, vd=vd, labels=L.class_map(vd, phys),
                   labels_exact=L.class_map(vd, exact), z_ee=z_ee, gt=gt,
                   held=[h.copy() for h in self.robot.held])
        return out
