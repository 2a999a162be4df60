"""A Kinect One-like depth camera: intrinsics, robot-calibrated extrinsics, rendering, noise.

Conventions. `intrinsics` K maps camera-frame points (OpenCV optical frame: x right, y down,
z forward) to pixel indices (u = column, v = row, pixel centres at integers). `extrinsics` is the
4x4 camera-to-world transform T_wc, so p_world = T_wc @ [p_cam, 1]. Depth is z in metres along the
optical axis, 0 where the sensor reports nothing (out of range, dropouts).
"""
from __future__ import annotations

import cv2
import mujoco
import numpy as np

# MuJoCo's camera frame is x right, y up, z backward; OpenCV's is x right, y down, z forward.
_MJ_TO_CV = np.diag([1.0, -1.0, -1.0])


def intrinsics(cam_cfg) -> np.ndarray:
    w, h = int(cam_cfg["width"]), int(cam_cfg["height"])
    return np.array([[float(cam_cfg["fx"]), 0.0, (w - 1) / 2.0],
                     [0.0, float(cam_cfg["fy"]), (h - 1) / 2.0],
                     [0.0, 0.0, 1.0]])


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Camera-to-world transform (OpenCV optical frame) of a camera at eye looking at target."""
    eye, target, up = (np.asarray(x, float) for x in (eye, target, up))
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = eye
    return T


def orbit_pose(cam_cfg, axis_xy, azimuth_offset_deg: float = 0.0) -> np.ndarray:
    """The configured camera pose, turned by azimuth_offset about the vertical axis through axis_xy."""
    p = cam_cfg["pose"]
    az = np.radians(float(p["azimuth"]) + azimuth_offset_deg)
    ax, ay = float(axis_xy[0]), float(axis_xy[1])
    eye = [ax + p["distance"] * np.cos(az), ay + p["distance"] * np.sin(az), p["height"]]
    return look_at(eye, [ax, ay, p["look_at_height"]])


def project(points_w: np.ndarray, K: np.ndarray, T_wc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) -> pixel coordinates (N, 2) and camera depth z (N,)."""
    R, t = T_wc[:3, :3], T_wc[:3, 3]
    pc = (np.asarray(points_w) - t) @ R
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * pc[:, 0] / z + K[0, 2]
        v = K[1, 1] * pc[:, 1] / z + K[1, 2]
    return np.stack([u, v], 1), z


def backproject(uv: np.ndarray, z: np.ndarray, K: np.ndarray, T_wc: np.ndarray) -> np.ndarray:
    """Pixels (N, 2) with depths (N,) -> world points (N, 3)."""
    uv, z = np.atleast_2d(uv).astype(float), np.atleast_1d(z).astype(float)
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    pc = np.stack([x, y, z], 1)
    return pc @ T_wc[:3, :3].T + T_wc[:3, 3]


class Camera:
    """Renders the scene through MuJoCo from a calibrated pose. Close it (or use `with`)."""

    def __init__(self, model: mujoco.MjModel, cam_cfg):
        self.cfg = cam_cfg
        self.width, self.height = int(cam_cfg["width"]), int(cam_cfg["height"])
        if self.width < 8 or self.height < 8:
            raise ValueError(f"camera width/height must be >= 8 px, got {self.width}x{self.height}")
        self.K = intrinsics(cam_cfg)
        self.model = model
        self.cam_id = model.camera("kinect").id
        model.cam_fovy[self.cam_id] = np.degrees(2 * np.arctan(self.height / 2.0 / float(cam_cfg["fy"])))
        if abs(float(cam_cfg["fx"]) - float(cam_cfg["fy"])) > 1e-9:
            raise ValueError("camera fx must equal fy (MuJoCo renders square pixels)")
        self._renderer: mujoco.Renderer | None = None
        self.T_wc = np.eye(4)

    @property
    def renderer(self) -> mujoco.Renderer:
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        return self._renderer

    def set_pose(self, T_wc: np.ndarray, data: mujoco.MjData) -> None:
        self.T_wc = np.asarray(T_wc, float).copy()
        R_mj = self.T_wc[:3, :3] @ _MJ_TO_CV
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, R_mj.ravel())
        self.model.cam_pos[self.cam_id] = self.T_wc[:3, 3]
        self.model.cam_quat[self.cam_id] = q
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)

    def render_depth(self, data) -> np.ndarray:
        """Noise-free z-depth (metres, float32); pixels with nothing in range are 0."""
        r = self.renderer
        r.enable_depth_rendering()
        r.update_scene(data, camera=self.cam_id)
        d = r.render().astype(np.float32).copy()
        r.disable_depth_rendering()
        d[(d < self.cfg["min_range"]) | (d > self.cfg["max_range"])] = 0.0
        return d

    def render_rgb(self, data) -> np.ndarray:
        r = self.renderer
        r.update_scene(data, camera=self.cam_id)
        return r.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def apply_noise(depth: np.ndarray, rng: np.random.Generator, cam_cfg) -> np.ndarray:
    """The Kinect v2 noise model of camera/kinect_one.yaml applied to a noise-free depth frame."""
    n = cam_cfg["noise"]
    d = depth.astype(np.float64).copy()
    valid = d > 0
    if not n["enabled"]:
        return depth.astype(np.float32)
    far_fill = np.where(valid, d, float(cam_cfg["max_range"]) * 2)
    k = np.ones((3, 3), np.uint8)
    lo = cv2.erode(far_fill, k)
    hi = cv2.dilate(far_fill, k)
    edge = valid & ((hi - lo) > n["discontinuity"])
    c0, c1, c2 = (float(c) for c in n["axial"])
    sigma = c0 + c1 * d + c2 * d * d
    d = np.where(valid, d + rng.standard_normal(d.shape) * sigma, 0.0)
    u = rng.random(d.shape)
    fly = edge & (u < n["p_flying"])
    drop = edge & (u >= n["p_flying"]) & (u < n["p_flying"] + n["p_dropout"])
    mix = rng.random(d.shape)
    d = np.where(fly, lo + mix * (hi - lo), d)
    d[drop] = 0.0
    d[rng.random(d.shape) < n["p_random_dropout"]] = 0.0
    d[(d < cam_cfg["min_range"]) | (d > cam_cfg["max_range"])] = 0.0
    q = float(n["quantum"])
    return (np.round(d / q) * q).astype(np.float32)
