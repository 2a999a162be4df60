import numpy as np
import pytest

from clothsim.camera import look_at
from clothsim.params import cloth_params
from clothsim.robot import ActionError
from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER, lateral_states
from clothsim.world import FREE, HOLDER, World


@pytest.fixture
def world(tiny_cfg):
    cfg = tiny_cfg("cloth.grid=[13,9]", "world.robot.patch_radius=0.06", "camera.width=256", "camera.height=212",
                   "camera.fx=182.75", "camera.fy=182.75")
    w = World(cloth_params(cfg["cloth"]), cfg["world"], cfg["camera"])
    yield w, cfg
    w.close()


def test_initial_position_hangs_from_a_corner(world):
    w, cfg = world
    w.initial_position(np.random.default_rng(3))
    sc, rb = w.scene, w.robot
    assert rb.holding(HOLDER) and not rb.holding(FREE)
    from clothsim.states import held_corner
    assert held_corner(sc, rb.held[HOLDER], cfg["world"]["states"]["held_corner_tol"]) >= 0
    # hanging below the gripper at the hang point, not stretched
    np.testing.assert_allclose(rb.pos(HOLDER), cfg["world"]["hang_point"], atol=1e-9)
    # the sheet hangs down from the gripper: its centre well below, nothing draped over the
    # gripper (on this coarse 13x9 grid the hem next to the held patch may stand up a cell or two)
    top = rb.pos(HOLDER)[2]
    assert sc.verts[:, 2].mean() < top - 0.15
    assert sc.verts[:, 2].max() < top + 2 * max(sc.cloth.spacing)
    assert sc.edge_strain().max() < 0.1
    assert np.isfinite(sc.verts).all()


def test_grasp_fails_and_says_so_far_from_the_cloth(world):
    w, _ = world
    w.initial_position(np.random.default_rng(0))
    r = w.robot.grasp(FREE, [0.5, -0.5, 0.3])
    assert not r.ok and "no cloth within" in r.message
    assert not w.robot.holding(FREE)
    with pytest.raises(ActionError, match="arm must be 0 or 1"):
        w.robot.grasp(2, [0, 0, 1])
    with pytest.raises(ActionError, match="finite world-frame 3D point"):
        w.robot.grasp(FREE, [0, np.nan, 1])


@pytest.mark.parametrize("one_layer", [True, False])
def test_a_grasp_pinches_one_layer_of_a_folded_sheet(one_layer):
    """A strip folded back on itself 1 cm behind: grasping its end takes that end's own layer only
    (the jaws open 8 mm); without patch_one_layer the 2.5 cm sphere also took the layer behind."""
    from types import SimpleNamespace

    from clothsim.robot import Robot

    s = np.arange(11) * 0.01                        # material position along the strip, m
    x = np.where(s <= 0.05, s, 0.10 - s)             # folded back at 5 cm ...
    z = np.where(s <= 0.05, 0.0, 0.01)               # ... 1 cm behind
    scene = SimpleNamespace(verts=np.stack([x, np.zeros(11), z], 1), uv=np.stack([s, np.zeros(11)], 1))
    rb = Robot(scene, {"grasp_radius": 0.03, "patch_radius": 0.025, "patch_max": 6, "patch_one_layer": one_layer,
                       "chase": {"time": 10.0, "tol": 0.001}})
    got = rb._pick_vertices(np.array([0.0, 0.0, -0.002]))
    assert got[0] == 0                               # the nearest vertex: the strip's end
    far = [int(i) for i in got if s[i] > 0.05]       # vertices of the layer behind
    if one_layer:
        assert sorted(got.tolist()) == [0, 1, 2] and not far
    else:
        assert far and 10 in far


def test_reach_limit_is_optional(world):
    w, _ = world
    reach = w.robot.cfg["reach"]
    assert not reach["enabled"]                     # off by default: any target is reached
    far = np.asarray(reach["center"], float) + [reach["radius"] + 0.05, 0.0, 0.0]
    assert w.robot.move(FREE, [far]).ok and np.linalg.norm(w.robot.pos(FREE) - far) < 0.01
    reach["enabled"] = True
    with pytest.raises(ActionError, match="out of reach"):
        w.robot.move(FREE, [[3.0, 0, 1.0]])


def test_rotate_turns_the_held_cloth_in_sim_time(world):
    w, _ = world
    w.initial_position(np.random.default_rng(1))
    sc = w.scene
    axis = w.robot.pos(HOLDER)
    ang0 = np.arctan2(*(sc.verts[:, :2] - axis[:2]).T[::-1]).copy()
    steps0 = sc.time_steps
    r = w.robot.rotate(HOLDER, np.pi / 2)
    assert r.ok
    assert sc.time_steps - steps0 >= int(90 / 180.0 / sc.dt)  # it took simulated time
    ang1 = np.arctan2(*(sc.verts[:, :2] - axis[:2]).T[::-1])
    far = np.linalg.norm(sc.verts[:, :2] - axis[:2], axis=1) > 0.05
    turn = np.angle(np.exp(1j * (ang1 - ang0)))[far]
    assert abs(np.median(turn) - np.pi / 2) < 0.35


def test_follow_edge_and_unfold_hold_two_corners(world):
    w, cfg = world
    w.initial_position(np.random.default_rng(2))
    sc, rb = w.scene, w.robot
    from clothsim.states import held_corner
    hc = held_corner(sc, rb.held[HOLDER], 0.05)
    c = sc.corners[(hc + 1) % 4]
    r = rb.grasp_vertex(FREE, int(c))
    assert r.ok, r.message
    r = rb.unfold()
    assert r.ok
    d = np.linalg.norm(rb.pos(HOLDER) - rb.pos(FREE))
    rest = np.linalg.norm(sc.uv[rb.held[HOLDER]].mean(0) - sc.uv[rb.held[FREE]].mean(0))
    assert d == pytest.approx(cfg["world"]["robot"]["unfold_spread"] * rest, rel=0.05)
    rb.release(FREE)
    start = sc.verts[sc.border[len(sc.border) // 3]].copy()
    path = np.stack([start, start + [0, 0, -0.05], start + [0, 0, -0.1]])
    r = rb.follow_edge(FREE, path)
    assert r.ok and rb.holding(FREE)
    # the pinch ended where the path ends, and the cloth came along (a held vertex is there)
    assert np.linalg.norm(rb.pos(FREE) - path[-1]) < 0.01
    assert np.linalg.norm(sc.verts[rb.held[FREE]] - path[-1], axis=1).min() < cfg["world"]["robot"]["patch_radius"] + 0.01


@pytest.mark.parametrize("slide", ["nearest", "hem"])
def test_a_hem_slide_keeps_the_hem_between_the_fingers(world, slide):
    """world.robot.slide: a pinch on the hem dragged into the sheet re-pinches the sheet (nearest)
    or keeps the hem, slid through the fingers to the hem point nearest the hand (hem)."""
    w, cfg = world
    w.initial_position(np.random.default_rng(2))
    sc, rb = w.scene, w.robot
    rb.cfg = dict(rb.cfg, slide=slide)
    centre = int(sc.index[sc.index.shape[0] // 2, sc.index.shape[1] // 2])
    border = set(sc.border.tolist())
    start_v = int(sc.border[len(sc.border) // 3])
    start, end = sc.verts[start_v].copy(), sc.verts[centre].copy()
    r = rb.follow_edge(FREE, np.linspace(start, end, 4))
    assert r.ok and rb.holding(FREE), r.message
    held = rb.held[FREE]
    if slide == "nearest":
        assert int(held[0]) not in border          # the fingers left the hem for the sheet
        return
    assert int(held[0]) in border
    d = np.linalg.norm(sc.verts[sc.border] - rb.pos(FREE), axis=1)
    # the pinch's centre is a local minimum of the distance to the hand along the border loop
    k = sc.border.tolist().index(int(held[0]))
    assert d[k] <= d[(k - 1) % len(d)] + 1e-6 and d[k] <= d[(k + 1) % len(d)] + 1e-6
    with pytest.raises(ValueError, match="world.robot.slide must be one of"):
        type(rb)(sc, dict(rb.cfg, slide="glide"))


def test_world_config_without_the_chase_or_the_drop_jitter_is_refused(world):
    w, cfg = world
    for bad in (None, {"time": 0, "tol": 0.001}, {"time": 10.0}, {"time": 10.0, "tol": "1mm"}):
        with pytest.raises(ValueError, match="world.robot.chase must be"):
            type(w.robot)(w.scene, {**w.robot.cfg, "chase": bad})
    for bad in (-0.01, None):
        ip = {**cfg["world"]["initial_position"], "drop_jitter": bad}
        with pytest.raises(ValueError, match="world.initial_position.drop_jitter must be"):
            World(cloth_params(cfg["cloth"]), {**cfg["world"], "initial_position": ip}, cfg["camera"])


# --- the state rule, on hand-made shapes (no physics) ---------------------------------------------

def _diamond(w):
    """The towel hanging as a flat diamond facing the camera at -y: corner 2 held at the top."""
    sc = w.scene
    uv = sc.uv - sc.uv[sc.corners[2]]
    diag = sc.uv[sc.corners[0]] - sc.uv[sc.corners[2]]
    a = -np.pi / 2 - np.arctan2(diag[1], diag[0])
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    xz = uv @ R.T
    return np.column_stack([xz[:, 0], np.zeros(len(xz)), 1.0 + xz[:, 1]])


def _fold(pos, sc, corner, reach, dy):
    """Fold the region within `reach` (material) of corner over the line at that distance."""
    c_mat = sc.uv[sc.corners[corner]]
    d = np.linalg.norm(sc.uv - c_mat, axis=1)
    flap = d < reach
    # fold line: perpendicular to the corner's direction from the sheet's centre, through the
    # point at `reach` from the corner; reflect the flap's positions across it (in x-z)
    cpos = pos[sc.corners[corner]]
    centre = pos.mean(0)
    n = (cpos - centre)
    n[1] = 0
    n /= np.linalg.norm(n)
    line = cpos - n * reach / np.sqrt(2)
    out = pos.copy()
    s = (pos[flap] - line) @ n
    out[flap] = pos[flap] - 2 * np.outer(np.maximum(s, 0), n)
    out[flap, 1] += dy
    return out, flap


def _state(w, pos, cfg):
    sc = w.scene
    sc.set_vertex_positions(pos)
    w.robot._attach(HOLDER, np.array([sc.corners[2]]))
    T = look_at([0, -0.8, 0.8], [0, 0, 0.8])
    w.camera.set_pose(T, sc.data)
    d = w.camera.render_depth(sc.data)
    gt = lateral_states(sc, w.robot.held[HOLDER], w.camera.K, T, d, cfg["world"]["states"])
    return gt


def test_state_rule_on_a_flat_diamond(world):
    w, cfg = world
    gt = _state(w, _diamond(w), cfg)
    assert gt["held_corner"] == 2
    assert gt["left"]["state"] == REAL_CORNER and gt["right"]["state"] == REAL_CORNER
    # each lateral corner is a whole side from the corner diagonal to the held one
    c = w.scene.cloth
    assert sorted([gt["left"]["diag_m"], gt["right"]["diag_m"]]) == pytest.approx(sorted([c.width, c.height]), abs=1e-6)


@pytest.mark.parametrize("dy,expect", [(0.02, BACKWARD), (-0.02, FORWARD_VISIBLE)])
def test_state_rule_on_folds(world, dy, expect):
    w, cfg = world
    pos = _diamond(w)
    pos, _ = _fold(pos, w.scene, 1, 0.12, dy)   # fold corner 1 over, behind (+y) or in front (-y)
    gt = _state(w, pos, cfg)
    side = "left" if gt["left"]["corner"] == 1 else "right"
    assert gt[side]["corner"] == 1
    assert gt[side]["state"] == expect, gt[side]
    if expect == BACKWARD:
        assert gt[side]["behind_m"] is None and gt[side]["ray_behind_m"] is None   # nothing behind the corner


def test_state_rule_on_a_curled_forward_fold(world):
    """Fold the corner forward, then fold its tip back between the flap and the sheet."""
    w, cfg = world
    sc = w.scene
    pos0 = _diamond(w)
    c0 = pos0[sc.corners[1]].copy()
    n = c0 - pos0.mean(0)
    n[1] = 0
    n /= np.linalg.norm(n)
    r1, r2 = 0.16, 0.06
    pos, _ = _fold(pos0, sc, 1, r1, -0.03)          # flap in front of the sheet (y = -0.03)
    c1 = c0 - np.sqrt(2) * r1 * n                    # where the folded corner now lies (x-z)
    tip = np.linalg.norm(sc.uv - sc.uv[sc.corners[1]], axis=1) < r2
    line2 = c1 + n * r2 / np.sqrt(2)
    s2 = (pos[tip] - line2) @ n
    pos[tip] = pos[tip] - 2 * np.outer(np.minimum(s2, 0), n)
    pos[tip, 1] = -0.015                             # between the sheet (y = 0) and the flap
    gt = _state(w, pos, cfg)
    side = "left" if gt["left"]["corner"] == 1 else "right"
    assert gt[side]["corner"] == 1
    assert gt[side]["state"] == FORWARD_HIDDEN, gt[side]
    assert 0.01 < gt[side]["behind_m"] < 0.025, gt[side]["behind_m"]   # the sheet 1.5 cm behind the tip
    # On this coarse grid the tip lies over the hole its flap left in the sheet: its exact pixel ray meets
    # no sheet behind it, and the radius of rule 5 finds the hole's rim.
    assert gt[side]["ray_behind_m"] is None


def test_ray_hits_find_the_triangles_a_pixel_ray_crosses():
    """Two triangles covering pixel (50, 50) at 1 m and 2 m (the far one tilted: its depth there is
    the perspective-correct one) and one beside it: the ray meets the first two at their depths."""
    from clothsim.states import ray_hits

    uv = np.array([[40.0, 40], [60, 40], [50, 60],          # near triangle, z = 1
                   [40, 40], [60, 40], [50, 60],            # far triangle, z from 1.5 to 3
                   [70, 70], [80, 70], [75, 80]])           # off the pixel
    z = np.array([1, 1, 1, 1.5, 1.5, 3.0, 1, 1, 1])
    faces = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    idx, d = ray_hits(uv, z, faces, (50, 50))
    assert idx.tolist() == [0, 1]
    # pixel (50, 50) is halfway up the far triangle in the image: 1/z interpolates to 1/2 (1/1.5 + 1/3)
    assert d == pytest.approx([1.0, 1 / (0.5 / 1.5 + 0.5 / 3.0)])
    idx, _ = ray_hits(uv, z, faces, (5, 5))
    assert len(idx) == 0


def test_ray_layer_behind_counts_the_rest_of_the_sheet_on_the_corners_ray():
    """The nearest triangle of the rest of the sheet (material >= g) crossing the corner's pixel ray
    more than the gap behind it; its flap (material < g) does not count, nor does a layer within the gap."""
    from types import SimpleNamespace

    from clothsim.states import ray_layer_behind

    uv = np.array([[50.0, 50],                                  # 0: the corner
                   [40, 40], [60, 40], [50, 60],                # 1-3: the sheet, 2 cm behind
                   [40, 40], [60, 40], [50, 60]])               # 4-6: its flap, 1 cm behind
    z = np.array([1.0, 1.02, 1.02, 1.02, 1.01, 1.01, 1.01])
    mat = np.zeros((7, 2))
    mat[1:4, 0], mat[4:7, 0] = 0.4, 0.05
    faces = np.array([[1, 2, 3], [4, 5, 6]])
    scene = SimpleNamespace(uv=mat, faces=faces)
    assert ray_layer_behind(scene, 0, 0.2, uv, z, 0.003) == pytest.approx(0.02)
    assert ray_layer_behind(scene, 0, 0.2, uv, z, 0.03) is None           # within the gap
    scene.faces = faces[1:]
    assert ray_layer_behind(scene, 0, 0.2, uv, z, 0.003) is None          # only the flap behind


@pytest.mark.slow
def test_painted_labels_agree_with_the_exact_mesh_labels(full_cfg):
    """Seed 003's painted-hem labels against the exact labelling, on full-size frames."""
    from clothsim.generate import make_configuration

    cfg = full_cfg("world.shape_change.probability=0")
    world, rec, rng = make_configuration(cfg, 11)
    tp = pp = ap = 0
    try:
        for k in range(4):
            f = world.render(world.view_pose(90.0 * k), rng)
            pred, truth = f["labels"] == 1, f["labels_exact"] == 1
            assert ((f["labels"] > 0) == f["vd"]).all() and ((f["labels_exact"] > 0) == f["vd"]).all()
            tp, pp, ap = tp + (pred & truth).sum(), pp + pred.sum(), ap + truth.sum()
    finally:
        world.close()
    assert ap > 500
    assert tp / pp > 0.9 and tp / ap > 0.95, (tp / pp, tp / ap)


def test_cover_shape_change_lays_one_flap_over_the_other_corner(tiny_cfg):
    """'cover': the free hand folds one lateral corner across the front of the sheet, then carries
    the other to just beyond where the first came to rest, in front of it."""
    from clothsim.generate import make_configuration
    from clothsim.states import held_corner

    cfg = tiny_cfg("world.shape_change.probability=1", "world.shape_change.modes.forward=0",
                   "world.shape_change.modes.backward=0", "world.shape_change.modes.curl=0")
    p = cfg["world"]["shape_change"]
    for seed in range(3, 13):       # a shape change needs the towel hung from a corner
        world, rec, rng = make_configuration(cfg, seed, shape_change=False)
        hc = held_corner(world.scene, world.robot.held[HOLDER], cfg["world"]["states"]["held_corner_tol"])
        if hc >= 0:
            break
        world.close()
    try:
        sc, rb = world.scene, world.robot
        assert hc >= 0
        grasped, paths, rest = [], [], []
        grasp_vertex, move = rb.grasp_vertex, rb.move

        def spy_grasp(arm, v):
            if grasped:      # the second grasp: where the first corner came to rest
                rest.append(sc.verts[sc.corners[grasped[0]]].copy())
            grasped.append(int(np.flatnonzero(sc.corners == v)[0]))
            return grasp_vertex(arm, v)

        def spy_move(arm, path):
            if rb.holding(arm):
                paths.append(np.asarray(path, float))
            return move(arm, path)

        rb.grasp_vertex, rb.move = spy_grasp, spy_move
        assert world.shape_change(rng) == "cover"
        assert sorted(grasped) == sorted([(hc + 1) % 4, (hc + 3) % 4])   # both free corners, in turn
        assert len(paths) == 2 and len(rb.held[1]) == 0                  # carried each, let go
        axis = rb.pos(HOLDER)
        toward = world.view_pose(0.0)[:3, 3] - axis
        toward[2] = 0
        toward /= np.linalg.norm(toward)
        land, first = paths[1][-1], rest[0]
        # the second corner lands gap in front of the first corner and cover_margin beyond it
        assert (land - first) @ toward == pytest.approx(p["gap"], abs=1e-6)
        side = land - first - ((land - first) @ toward) * toward
        assert np.linalg.norm(side[:2]) == pytest.approx(p["cover_margin"], abs=1e-6)
        assert land[2] == pytest.approx(first[2] - 0.5 * p["cover_margin"], abs=1e-6)
    finally:
        world.close()


def test_alternating_mesh_is_its_own_mirror_image_with_the_grids_vertices(tiny_cfg):
    """MuJoCo's grid splits every cell along the same diagonal (a chiral sheet); the default mesh
    alternates them, so the sheet folded on the image's left is the mirror of one folded on its
    right. Vertices, their order and texture coordinates stay the grid's."""
    from clothsim.scene import ClothScene

    def tris(sc):
        m = sc.model
        el = m.flex_elem[m.flex_elemdataadr[0]:m.flex_elemdataadr[0] + 3 * m.flex_elemnum[0]].reshape(-1, 3)
        return {tuple(sorted(map(tuple, sc.ij[t]))) for t in el}

    cfg = tiny_cfg("world.cloth_mesh=alternating")
    grid = ClothScene(cloth_params(cfg["cloth"]), {**cfg["world"], "cloth_mesh": "grid"})
    alt = ClothScene(cloth_params(cfg["cloth"]), cfg["world"])
    nx, ny = alt.cloth.grid
    np.testing.assert_allclose(alt.verts, grid.verts, atol=1e-6)
    m, g = alt.model, grid.model
    np.testing.assert_allclose(m.flex_texcoord, g.flex_texcoord, atol=1e-6)
    assert m.flex_elemnum[0] == g.flex_elemnum[0] == 2 * (nx - 1) * (ny - 1)
    def mirror(T, nx, ny, axis):      # reflect the triangles' grid cells about a midline
        f = (lambda i, j: (nx - 1 - i, j)) if axis == 0 else (lambda i, j: (i, ny - 1 - j))
        return {tuple(sorted(f(i, j) for i, j in t)) for t in T}

    assert mirror(tris(alt), nx, ny, 0) == tris(alt)
    assert mirror(tris(grid), nx, ny, 0) != tris(grid)
    # every cloth's mesh is the mirror of itself about one of its midlines
    from clothsim.configs import compose
    from omegaconf import OmegaConf
    for name in ("train", "a", "b", "c", "d"):
        c = OmegaConf.to_container(compose("generate", [f"cloth={name}"]), resolve=True)
        sc = ClothScene(cloth_params(c["cloth"]), c["world"])
        T = tris(sc)
        assert mirror(T, *sc.cloth.grid, 0) == T or mirror(T, *sc.cloth.grid, 1) == T, name
    with pytest.raises(ValueError, match="world.cloth_mesh"):
        ClothScene(cloth_params(cfg["cloth"]), {**cfg["world"], "cloth_mesh": "hex"})


def test_hidden_turn_counts_what_a_half_turn_shows(tiny_cfg, tmp_path, load_script):
    """scripts/hidden_turn.py: the opposite view on an orbit (and an error without one), and on a
    4-view dataset the rebuilt configurations give back the stored states, every hidden point is
    counted once, and its visibility is read from the stored views."""
    from clothsim.dataset import Dataset
    from clothsim.generate import generate

    ht = load_script("scripts/hidden_turn.py")
    vis = np.zeros((4, 4), bool)
    vis[2, 1] = vis[3, 3] = True
    angles = [0.0, 90.0, 180.0, 270.0]
    assert ht.turn_visibility(angles, vis, 0, 1, 30) == {"opposite": True, "near_opposite": True, "any": True}
    assert ht.turn_visibility(angles, vis, 0, 3, 30) == {"opposite": False, "near_opposite": False, "any": True}
    assert ht.turn_visibility(angles, vis, 0, 3, 90)["near_opposite"]
    assert ht.turn_visibility(angles, vis, 1, 0, 180) == {"opposite": False, "near_opposite": False, "any": False}
    with pytest.raises(ValueError, match="no view opposite view 0"):
        ht.turn_visibility([0.0, 120.0, 240.0], vis[:3], 0, 1, 30)

    out = tmp_path / "four_views"
    generate(tiny_cfg("data.views=4", "data.configurations=3", "seed=0"), out, progress=False)
    ds = Dataset(out)
    hidden = {(i, v, s) for i in range(len(ds)) for s in ("left", "right")
              for v, st in enumerate(ds.configuration(i)[f"{s}_state"]) if st in ht.HIDDEN}
    assert hidden, "the seed should give the tiny dataset some hidden corners"
    points = ht.main([str(out), "--workers", "1", "--out", str(tmp_path / "p.jsonl")])
    assert {(p["configuration"], p["view"], p["side"]) for p in points} == hidden and len(points) == len(hidden)
    gap = tiny_cfg()["world"]["states"]["layer_gap"]
    for p in points:
        c = ds.configuration(p["configuration"])
        assert p["opposite"] == bool(c["corner_visible"][(p["view"] + 2) % 4, p["corner"]])
        assert p["any"] == bool(c["corner_visible"][:, p["corner"]].any())
        if p["state"] == "forward_hidden":     # rule 5 saw a layer more than layer_gap behind
            assert p["behind_m"] > gap
        assert p["ray_behind_m"] is None or p["ray_behind_m"] > gap
    assert any(p["state"] == "forward_hidden" for p in points)    # the branch above ran
    # the layer table's bins and readings, on points made up for it
    made = [{"state": "forward_hidden", "ray_behind_m": d, "read": r}
            for d, r in ((None, "folded_backward"), (0.006, "folded_backward"), (0.008, "forward_hidden"),
                         (0.01, "folded_backward"), (0.03, "forward_hidden"), (0.05, "forward_hidden"))]
    made.append({"state": "folded_backward", "ray_behind_m": None, "read": "folded_backward"})   # not counted
    rows = ht.layer_table(made, 0.01).splitlines()
    assert rows[1].startswith("no layer on the ray") and rows[1].endswith(" 1  folded_backward 1"), rows
    assert rows[2].startswith("<= 10 mm") and rows[2].endswith(" 3  folded_backward 2, forward_hidden 1"), rows
    assert rows[3].startswith("> 10 mm") and rows[3].endswith(" 2  forward_hidden 2"), rows
    assert rows[4] == "gap percentiles 0/25/50/75/100 (mm): 6.0 8.0 10.0 30.0 50.0", rows
    assert len((tmp_path / "p.jsonl").read_text().splitlines()) == len(points)


def test_hem_distance_rebuilds_and_bins_the_border_distance(tiny_cfg, tmp_path, load_script):
    """scripts/hem_distance.py: rebuilt views give back the stored exact labels (a tampered label is
    an error), every exact-physical pixel lies within exact_radius of a projected border point, and
    the bins count each true non-physical pixel once with the model's accuracy."""
    from clothsim.dataset import Dataset
    from clothsim.generate import generate, manifest_generate_config
    from clothsim.labels import PHYSICAL

    hd = load_script("scripts/hem_distance.py")
    out = tmp_path / "d"
    generate(tiny_cfg("data.configurations=1", "seed=3"), out, progress=False)
    ds = Dataset(out)
    cfg = manifest_generate_config(ds.manifest["config"])
    c = ds.configuration(0)
    dists = hd.border_distance((cfg, 0, int(c["meta"]["seed"]), c["labels_exact"]))
    radius = cfg["world"]["labels"]["exact_radius"]
    for v, img in enumerate(dists):
        assert img.shape == c["labels_exact"][v].shape
        on = np.nonzero(c["labels_exact"][v] > 0)
        truth, d = c["labels_exact"][v][on], img[on]
        assert (truth == PHYSICAL).any()
        assert (d[truth == PHYSICAL] == 0).all()           # within the labels' disk of a (visible) border point
        assert d[truth != PHYSICAL].max() > radius        # some folds lie away from the border
    # the script end to end, the released own model reading the stored (mm-quantised) frames
    hd.main([str(out), "--own", "models/own.onnx", "--workers", "1", "--out", str(tmp_path / "t.txt")])
    lines = (tmp_path / "t.txt").read_text().splitlines()
    assert lines[0].startswith(f"{out}: 1 configurations") and lines[-1].startswith("all")
    bad = c["labels_exact"].copy()
    r, col = np.argwhere(bad[0] > 0)[0]
    bad[0, r, col] = 3 - bad[0, r, col]
    with pytest.raises(RuntimeError, match="rebuilt exact labels differ"):
        hd.border_distance((cfg, 0, int(c["meta"]["seed"]), bad))
    # the bins, on made-up pixels: distances of 4 non-physical pixels (2 misread) and 1 physical
    dist = np.array([0.5, 2.0, 5.0, 12.0, 30.0])
    phys = np.array([True, False, False, False, False])
    right = np.array([True, False, True, False, True])
    text, rows = hd.bin_table(dist, phys, right, 3.0)
    assert [r["pixels"] for r in rows] == [1, 1, 0, 1, 1] and [r["right"] for r in rows] == [0, 1, 0, 0, 1]
    assert [r["share_of_misread"] for r in rows] == [0.5, 0.0, 0.0, 0.5, 0.0]
    assert text.splitlines()[-1].split()[:2] == ["all", "4"]


def test_hem_fold_persistence_folds_border_points_and_measures_the_layers(tiny_cfg, capsys, load_script):
    """scripts/hem_fold_persistence.py: on the flat sheet the nearest other layer of a vertex is its
    nearest grid neighbour at least FAR away; a run folds only non-corner border points, brings another layer of
    the sheet nearer to the pinched vertex than on the flat sheet, and reports each fold's width,
    face and layer distances before the release and after."""
    import argparse

    hf = load_script("scripts/hem_fold_persistence.py")
    cfg = tiny_cfg()
    with World(cloth_params(cfg["cloth"]), cfg["world"], cfg["camera"]) as w:   # the flat sheet
        nx, ny = w.cloth.grid
        spacing = sorted(s for s in (w.cloth.width / (nx - 1), w.cloth.height / (ny - 1)) if s >= hf.FAR)[0]
        for v in (int(w.scene.corners[0]), int(w.scene.border[3]), w.scene.nvert // 2):
            assert hf.nearest_layer(w.scene, v) == pytest.approx(spacing, abs=1e-6)
    args = argparse.Namespace(folds=2, width=(0.10, 0.12), gap=0.01, clear=0.1, follow=1.0, tol=0.005)
    rows = hf.run((cfg, 5, args))
    assert len(rows) == 2
    with World(cloth_params(cfg["cloth"]), cfg["world"], cfg["camera"]) as w:
        corners, border = set(w.scene.corners.tolist()), set(w.scene.border.tolist())
    for seed, v, width, side, before, after in rows:
        assert seed == 5 and v in border and v not in corners
        assert 0.10 <= width <= 0.12 and side in (1.0, -1.0)
        # folds about two grid spacings wide bring another layer nearer than the flat sheet's
        assert 0 < before < spacing and 0 < after < 1
    assert min(r[4] for r in rows) < 0.015      # one of them formed: a layer within --touch's default
    assert hf.main(["--cloth", "train", "--configurations", "1", "--folds", "1", "--workers", "1",
                    "--set", "cloth.grid=[9,7]", "--set", "world.settle.max_time=1.0", "--follow", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "cloth train cloth.grid=[9,7] world.settle.max_time=1.0: 1 hem folds on 1 configurations" in out
    with pytest.raises(SystemExit):
        hf.main(["--width", "0.05", "0.01"])
