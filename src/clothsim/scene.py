"""The MuJoCo scene: a flex cloth, a table to crumple it on, two mocap grippers, a camera.

The cloth is a 2D grid flexcomp with self-collision. Each gripper owns a pool of inactive
`connect` equalities that are re-pointed at vertex bodies to grasp (DESIGN.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from .params import ClothParams

TEX_SIZE = 512  # texels per side of the cloth texture (painted hem)


class SimulationError(RuntimeError):
    """The simulation blew up (NaN, over-stretch, runaway speed) or dropped the cloth."""


@dataclass
class Health:
    finite: bool
    max_stretch: float
    max_speed: float
    min_z: float


def _cloth_mesh(cloth: ClothParams, world: dict, z: float) -> str:
    """The flexcomp's geometry attributes. MuJoCo's grid splits every cell along the same diagonal,
    which makes the sheet chiral: its mirror image is another mesh, and folds then behave
    differently on the image's left and right. "alternating" splits neighbouring cells along
    opposite diagonals (a mesh equal to its mirror image), with the grid's vertices, vertex
    order and texture coordinates."""
    nx, ny = cloth.grid
    sx, sy = cloth.spacing
    kind = world.get("cloth_mesh", "grid")
    if kind == "grid":
        return f'type="grid" count="{nx} {ny} 1" spacing="{sx} {sy} 1" pos="0 0 {z}"'
    if kind != "alternating":
        raise ValueError(f"world.cloth_mesh must be 'grid' or 'alternating', got {kind!r}")
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    I, J = I.ravel(), J.ravel()
    pts = np.stack([(I - (nx - 1) / 2) * sx, (J - (ny - 1) / 2) * sy, np.full(I.size, z)], 1)
    tex = np.stack([I / (nx - 1), J / (ny - 1)], 1)
    tris = []
    for i in range(nx - 1):
        for j in range(ny - 1):
            a, b, c, d = i * ny + j, (i + 1) * ny + j, (i + 1) * ny + j + 1, i * ny + j + 1
            tris += [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
    fmt = lambda x: " ".join(f"{v:.7g}" for v in np.ravel(x))
    return f'type="direct" point="{fmt(pts)}" element="{fmt(tris)}" texcoord="{fmt(tex)}"'


def build_xml(cloth: ClothParams, world: dict) -> str:
    nx, ny = cloth.grid
    sx, sy = cloth.spacing
    patch = int(world["robot"]["patch_max"])
    th = world["table"]
    eqs = "\n".join(
        f'<connect name="g{g}_{k}" body1="gripper{g}" body2="world" anchor="0 0 0" active="false"/>'
        for g in (0, 1) for k in range(patch))
    home = world["robot"]["home"]
    grippers = "\n".join(
        f'''<body name="gripper{g}" mocap="true" pos="{home[g][0]} {home[g][1]} {home[g][2]}">
          <geom type="box" size="0.012 0.004 0.025" pos="0 0.008 0.02" rgba=".2 .2 .25 1" contype="0" conaffinity="0" group="1"/>
          <geom type="box" size="0.012 0.004 0.025" pos="0 -0.008 0.02" rgba=".2 .2 .25 1" contype="0" conaffinity="0" group="1"/>
          <geom type="cylinder" size="0.02 0.02" pos="0 0 0.065" rgba=".3 .3 .35 1" contype="0" conaffinity="0" group="1"/>
        </body>''' for g in (0, 1))
    return f"""
<mujoco model="towel">
  <compiler autolimits="true"/>
  <option timestep="{world['timestep']}" integrator="{world['integrator']}" solver="{world['solver']}"/>
  <statistic extent="2" center="0 0 0.8"/>
  <visual>
    <global offwidth="1024" offheight="1024"/>
    <map znear="0.02" zfar="5"/>
    <quality shadowsize="0"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>
  <asset>
    <texture name="hem" type="2d" builtin="flat" width="{TEX_SIZE}" height="{TEX_SIZE}" rgb1="1 1 1"/>
    <material name="cloth" texture="hem" specular="0" shininess="0"/>
  </asset>
  <worldbody>
    <camera name="kinect" pos="0 -1 0.75" xyaxes="1 0 0 0 0 1" fovy="60"/>
    <body name="table" mocap="true" pos="0 0 {th['height'] - 0.02}">
      <geom type="box" size="{th['half_size'][0]} {th['half_size'][1]} 0.02" rgba=".45 .4 .35 1"/>
    </body>
    {grippers}
    <flexcomp name="cloth" {_cloth_mesh(cloth, world, th['height'] + 0.2)}
              radius="{cloth.radius}" dim="2" mass="{cloth.mass}" material="cloth">
      <edge equality="false"/>
      <contact selfcollide="auto" condim="3" friction="{cloth.friction}" solref="0.01 1"/>
      <elasticity young="{cloth.young}" poisson="{cloth.poisson}" thickness="{cloth.thickness}"
                  elastic2d="both" damping="{cloth.damping}"/>
    </flexcomp>
  </worldbody>
  <equality>
    {eqs}
  </equality>
</mujoco>
"""


class ClothScene:
    """Owns model and data, steps physics, and reports the cloth's health."""

    def __init__(self, cloth: ClothParams, world: dict):
        self.cloth = cloth
        self.world = world
        self.model = mujoco.MjModel.from_xml_string(build_xml(cloth, world))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.flex = 0
        adr, num = m.flex_vertadr[0], m.flex_vertnum[0]
        self.vert_body = m.flex_vertbodyid[adr:adr + num].copy()
        self.nvert = int(num)
        jnt = m.body_jntadr[self.vert_body]
        self.qadr = m.jnt_qposadr[jnt][:, None] + np.arange(3)[None, :]
        self.vadr = m.jnt_dofadr[jnt][:, None] + np.arange(3)[None, :]
        m.dof_damping[self.vadr.ravel()] = float(world["air_damping"])
        self.gripper_mocap = [m.body_mocapid[m.body(f"gripper{g}").id] for g in (0, 1)]
        self.gripper_body = [m.body(f"gripper{g}").id for g in (0, 1)]
        self.table_mocap = m.body_mocapid[m.body("table").id]
        patch = int(world["robot"]["patch_max"])
        self.eq_ids = [[m.equality(f"g{g}_{k}").id for k in range(patch)] for g in (0, 1)]
        ea, en = m.flex_edgeadr[0], m.flex_edgenum[0]
        ta, tn = m.flex_elemdataadr[0], m.flex_elemnum[0]
        self.faces = m.flex_elem[ta:ta + 3 * tn].reshape(tn, 3).copy()   # triangles, flex vertex indices
        self.edge_slice = slice(ea, ea + en)
        mujoco.mj_forward(m, self.data)
        p0 = self.data.flexvert_xpos[adr:adr + num].copy()
        # Material coordinates (metres on the flat cloth) and grid indices of each vertex.
        self.uv = p0[:, :2] - p0[:, :2].min(axis=0)
        sx, sy = cloth.spacing
        self.ij = np.stack([np.rint(self.uv[:, 0] / sx), np.rint(self.uv[:, 1] / sy)], 1).astype(int)
        nx, ny = cloth.grid
        self.index = -np.ones((nx, ny), int)
        self.index[self.ij[:, 0], self.ij[:, 1]] = np.arange(num)
        self.corners = np.array([self.index[0, 0], self.index[nx - 1, 0],
                                 self.index[nx - 1, ny - 1], self.index[0, ny - 1]])
        self.border = np.concatenate([self.index[:, 0], self.index[nx - 1, 1:], self.index[::-1, ny - 1][1:],
                                      self.index[0, ::-1][1:-1]])  # closed loop, no repeats
        self.time_steps = 0
        # whether the last settle() came to rest (False: its max_time ran out with the cloth moving)
        self.settled = True

    # --- state ---------------------------------------------------------------------------------
    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def verts(self) -> np.ndarray:
        a = self.model.flex_vertadr[0]
        return self.data.flexvert_xpos[a:a + self.nvert]

    def vert_speeds(self) -> np.ndarray:
        return np.linalg.norm(self.data.qvel[self.vadr], axis=1)

    def set_vertex_positions(self, pos: np.ndarray) -> None:
        """Place the vertices (used once, on the flat sheet before the drop)."""
        m, d = self.model, self.data
        d.qpos[self.qadr] = pos - m.body_pos[self.vert_body]
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)

    def health(self) -> Health:
        d = self.data
        finite = bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
        if not finite:
            return Health(False, float("inf"), float("inf"), float("-inf"))
        L = d.flexedge_length[self.edge_slice]
        L0 = self.model.flexedge_length0[self.edge_slice]
        return Health(True, float(np.max(L / L0 - 1.0)), float(self.vert_speeds().max()),
                      float(self.verts[:, 2].min()))

    def edge_strain(self) -> np.ndarray:
        return self.data.flexedge_length[self.edge_slice] / self.model.flexedge_length0[self.edge_slice] - 1.0

    def check(self) -> None:
        h = self.health()
        lim = self.world["limits"]
        if not h.finite:
            raise SimulationError("simulation produced NaN/inf")
        if h.max_stretch > lim["max_stretch"]:
            raise SimulationError(f"cloth over-stretched: edge strain {h.max_stretch:.2f} > {lim['max_stretch']}")
        if h.max_speed > lim["max_speed"]:
            raise SimulationError(f"vertex speed {h.max_speed:.1f} m/s > {lim['max_speed']}")
        if h.min_z < self.world["floor_z"]:
            raise SimulationError("cloth dropped (below the floor)")

    # --- stepping ------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)
        self.time_steps += n

    def settle(self) -> tuple[bool, float]:
        """Step until the fastest vertex is slower than speed_tol for hold_time (or max_time).

        Returns (settled, simulated seconds)."""
        s = self.world["settle"]
        chunk = 5
        need = int(round(s["hold_time"] / self.dt))
        limit = int(round(s["max_time"] / self.dt))
        calm, steps = 0, 0
        while steps < limit:
            self.step(chunk)
            steps += chunk
            calm = calm + chunk if self.vert_speeds().max() < s["speed_tol"] else 0
            if steps % 100 == 0:
                self.check()
            if calm >= need:
                self.check()
                self.settled = True
                return True, steps * self.dt
        self.check()
        self.settled = False
        return False, steps * self.dt
