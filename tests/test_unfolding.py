"""The planner on hand-made cloth shapes (no physics), the controller's input checks, the
ground-truth scoring, and one closed-loop attempt."""
import json
import os

import numpy as np
import pytest
from omegaconf import OmegaConf

from clothsim import labels as L
from clothsim.camera import look_at
from clothsim.edges import edge_set
from clothsim.env import ACTIONS
from clothsim.params import cloth_params
from clothsim.scoring import outcome
from clothsim.states import BACKWARD, FORWARD_HIDDEN, FORWARD_VISIBLE, REAL_CORNER
from clothsim.world import HOLDER, World
from unfolding.controller import Controller, OracleController, check_observation
from unfolding.corners import analyse, lowest_point
from unfolding.policy import FoldingPolicy
from unfolding.report import summarise, wilson

from .test_world import _diamond, _fold, _state


@pytest.fixture
def eval_cfg():
    from clothsim.configs import compose

    # the geometric pattern: these tests need no trained corner-state model (test_statenet.py
    # drives the learned one)
    return OmegaConf.to_container(compose("evaluate", ["policy.pattern=geometric"]), resolve=True)


@pytest.fixture
def world(tiny_cfg):
    # a coarse cloth, but the real 512 x 424 camera: the planner's pixel sizes are the defaults
    cfg = tiny_cfg("cloth.grid=[13,9]", "world.robot.patch_radius=0.06", "camera.width=512",
                   "camera.height=424", "camera.fx=365.5", "camera.fy=365.5")
    w = World(cloth_params(cfg["cloth"]), cfg["world"], cfg["camera"])
    yield w, cfg
    w.close()


def _frame(w, cfg, pos):
    """Render a hand-made shape held at corner 2; the robot's observation plus oracle edges."""
    gt = _state(w, pos, cfg)              # sets the shape, holds corner 2, poses the camera
    T = look_at([0, -0.8, 0.8], [0, 0, 0.8])
    sc = w.scene
    sc.data.mocap_pos[sc.gripper_mocap[HOLDER]] = sc.verts[sc.corners[2]]
    sc.data.mocap_pos[sc.table_mocap] = [0, 0, -10]   # as after the initial position's lift
    w.camera.set_pose(T, sc.data)
    depth = w.camera.render_depth(sc.data)
    lab = cfg["world"]["labels"]
    z = float((sc.verts[sc.corners[2]] - T[:3, 3]) @ T[:3, 2])
    vd = edge_set(depth, z, lab["gamma"], lab["canny"]["low"], lab["canny"]["high"], lab["canny"]["aperture"])
    ex = L.exact_labels(vd, sc.verts, sc.border, w.camera.K, T, depth, lab, cfg["world"]["states"]["visibility_tol"])
    labels = L.class_map(vd, ex)
    poses = np.zeros((2, 7), np.float32)
    poses[:, 3] = 1
    poses[HOLDER, :3] = sc.verts[sc.corners[2]]
    poses[1, :3] = [0.5, 0.3, 1.4]
    obs = {"depth": depth, "intrinsics": w.camera.K.astype(np.float32), "extrinsics": T.astype(np.float32),
           "gripper_poses": poses, "grippers_closed": np.array([1, 0], np.int8)}
    rows, cols = np.nonzero(labels)
    return obs, (rows, cols, (labels[rows, cols] == 1).astype(np.float32)), gt, z


@pytest.mark.parametrize("fold,expect", [(None, REAL_CORNER), (0.02, BACKWARD), (-0.06, FORWARD_VISIBLE)])
def test_corner_analysis_agrees_with_the_mesh_state_rule(world, eval_cfg, fold, expect):
    w, cfg = world
    pos = _diamond(w)
    if fold is not None:
        pos, _ = _fold(pos, w.scene, 1, 0.12, fold)   # corner 1 folded behind (+y) / in front (-y; 6 cm so that
        # Canny sees the flap: 2 cm is 7 grey levels of the 8-bit band)
    obs, edges, gt, z = _frame(w, cfg, pos)
    a = analyse(obs["depth"], z, cfg["world"]["labels"]["gamma"], *edges, eval_cfg["policy"]["corners"])
    side = "left" if gt["left"]["corner"] == 1 else "right"
    other = "right" if side == "left" else "left"
    assert gt[side]["state"] == expect
    assert a[side].state == expect, (a[side].reason, [(len(b.pixels), b.p_physical) for b in a[side].branches])
    assert a[other].state == gt[other]["state"] == REAL_CORNER
    # the lateral point found in the image is the mesh's lateral vertex: the same column; along a
    # near-vertical crease several vertices tie for it, so the row agrees within one grid cell
    dc, dr = np.abs(np.subtract(a[side].pixel, gt[side]["pixel"]))
    cell_px = obs["intrinsics"][0, 0] * max(w.scene.cloth.spacing) / z
    assert dc < 2 and dr < cell_px, (a[side].pixel, gt[side]["pixel"], cell_px)


def test_policy_grasps_the_real_corner_at_its_3d_position(world, eval_cfg):
    w, cfg = world
    obs, edges, gt, _ = _frame(w, cfg, _diamond(w))
    pol = FoldingPolicy(eval_cfg["policy"], cfg["world"]["labels"]["gamma"])
    d = pol.act(obs, edges)
    assert d.name == "grasp" and d.action["arm"] == 1
    corners = w.scene.verts[w.scene.corners[[1, 3]]]
    err = np.linalg.norm(corners - d.action["target"], axis=1).min()
    assert err < cfg["world"]["robot"]["grasp_radius"], err
    # the next frame shows the free hand closed: the policy spreads the cloth, then unfolds
    obs["grippers_closed"] = np.array([1, 1], np.int8)
    assert pol.act(obs, edges).name == "move"
    assert pol.act(obs, edges).name == "unfold"


def test_policy_waits_for_a_moving_cloth_then_acts(world, eval_cfg):
    w, cfg = world
    obs, edges, gt, _ = _frame(w, cfg, _diamond(w))
    pc = dict(eval_cfg["policy"], wait={"max_waits": 2})
    pol = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"])
    moving = dict(obs, settled=np.array([0], np.int8))
    # a frame taken while the cloth still moved is not acted on: Wait, up to max_waits in a row
    waits = [pol.act(moving, edges) for _ in range(2)]
    assert [d.name for d in waits] == ["wait", "wait"] and all(d.analysis is None for d in waits)
    assert waits[0].action["type"] == ACTIONS.index("wait")
    # then the frame it has is acted on, and the count starts again after an analysed frame
    assert pol.act(moving, edges).name == "grasp"
    pol.reset()
    assert pol.act(dict(obs, settled=np.array([1], np.int8)), edges).name == "grasp"
    pol.reset()
    assert pol.act(obs, edges).name == "grasp"          # no flag (another robot): still
    off = FoldingPolicy(dict(pc, wait={"max_waits": 0}), cfg["world"]["labels"]["gamma"])
    assert off.act(moving, edges).name == "grasp"


def test_policy_rotates_when_both_sides_fold_backward(world, eval_cfg):
    w, cfg = world
    pos, _ = _fold(_diamond(w), w.scene, 1, 0.12, 0.02)
    pos, _ = _fold(pos, w.scene, 3, 0.12, 0.02)
    obs, edges, gt, _ = _frame(w, cfg, pos)
    assert gt["left"]["state"] == gt["right"]["state"] == BACKWARD
    pol = FoldingPolicy(eval_cfg["policy"], cfg["world"]["labels"]["gamma"])
    d = pol.act(obs, edges)
    assert d.name == "rotate" and d.action["arm"] == 0
    assert d.action["angle"][0] == pytest.approx(np.radians(eval_cfg["policy"]["rotate_deg"]))
    # after max_rotations fruitless turns it shakes instead
    for _ in range(eval_cfg["policy"]["max_rotations"] - 1):
        assert pol.act(obs, edges).name == "rotate"
    assert pol.act(obs, edges).name == "shake"


def test_lowest_point_is_the_diagonal_corner_and_never_a_grasp_target(world, eval_cfg):
    w, cfg = world
    obs, edges, gt, z = _frame(w, cfg, _diamond(w))
    gamma = cfg["world"]["labels"]["gamma"]
    ccfg = dict(eval_cfg["policy"]["corners"])
    a = analyse(obs["depth"], z, gamma, *edges, ccfg)
    assert np.hypot(*np.subtract(lowest_point(a["mask"]), gt["corner_pixels"][0])) < 3   # corner 0: diagonal to 2
    assert a["left"].state == a["right"].state == REAL_CORNER
    # with an exclusion radius that reaches the lateral corners, neither may be grasped
    ccfg["diagonal_px"] = 10_000
    b = analyse(obs["depth"], z, gamma, *edges, ccfg)
    for side in ("left", "right"):
        assert b[side].state != REAL_CORNER and "lowest point" in b[side].reason


def test_policy_prefers_a_graspable_side_to_the_one_that_just_failed(world, eval_cfg):
    w, cfg = world
    pos, _ = _fold(_diamond(w), w.scene, 1, 0.12, 0.02)     # one side backward, the other a real corner
    obs, edges, gt, _ = _frame(w, cfg, pos)
    pol = FoldingPolicy(eval_cfg["policy"], cfg["world"]["labels"]["gamma"])
    real = "left" if gt["left"]["state"] == REAL_CORNER else "right"
    pol.avoid_side = real
    d = pol.act(obs, edges)
    assert d.name == "grasp" and d.side == real


def test_regrasp_hangs_the_towel_from_the_diagonal_corner_and_swaps_the_hands(world, eval_cfg):
    w, cfg = world
    pos, _ = _fold(_diamond(w), w.scene, 1, 0.12, 0.02)
    pos, _ = _fold(pos, w.scene, 3, 0.12, 0.02)        # both sides backward: rotate, rotate, shake, ...
    obs, edges, gt, _ = _frame(w, cfg, pos)
    pc = eval_cfg["policy"]
    assert pc["recover"] == "regrasp"
    pol = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"])
    names = [pol.act(obs, edges).name for _ in range(2 * pc["max_rotations"] + pc["max_shakes"])]
    assert names == (["rotate"] * pc["max_rotations"] + ["shake"]) * pc["max_shakes"] + ["rotate"] * pc["max_rotations"]
    d = pol.act(obs, edges)                            # a second shake would repeat the first: regrasp
    assert d.name == "grasp" and d.phase == "regrasp" and d.action["arm"] == 1
    low = w.scene.verts[w.scene.corners[0]]
    assert np.linalg.norm(d.action["target"] - low) < cfg["world"]["robot"]["grasp_radius"]
    obs["grippers_closed"] = np.array([1, 1], np.int8)
    d = pol.act(obs, edges)
    assert d.name == "move" and d.action["arm"] == 1
    assert d.action["path"][-1][2] == pytest.approx(obs["gripper_poses"][0][2])   # level with the presenting hand
    d = pol.act(obs, edges)
    assert d.name == "release" and d.action["arm"] == 0 and (pol.holder, pol.free) == (1, 0)
    obs["grippers_closed"] = np.array([0, 1], np.int8)
    d = pol.act(obs, edges)
    assert d.name == "move" and d.action["arm"] == 0                     # the old holder leaves the view
    d = pol.act(obs, edges)
    assert d.name == "move" and d.action["arm"] == 1
    np.testing.assert_allclose(d.action["path"][-1], obs["gripper_poses"][0][:3], atol=1e-6)
    assert pol.phase == "analyse"
    check_observation(obs)                                              # only the new holder closed: fine


def test_regrasp_lifts_the_towel_first_when_its_silhouette_reaches_the_frames_bottom(world, eval_cfg):
    """A lowest point cut off by the frame's bottom is not the diagonal corner: the presenting hand
    lifts the towel and the frame is looked at again; a frame whose cloth ends above the bottom, a
    lift that would take the hand out of the frame's top, or lift_m 0 grasp at once."""
    from unfolding.corners import silhouette

    w, cfg = world
    obs, edges, gt, z = _frame(w, cfg, _diamond(w))
    gamma = cfg["world"]["labels"]["gamma"]
    pc = eval_cfg["policy"]
    rc = pc["regrasp"]
    mask = silhouette(obs["depth"], z, gamma, pc["corners"]["close_px"])
    low = lowest_point(mask)
    assert low[1] < mask.shape[0] - 1 - rc["bottom_px"]
    cut = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in obs.items()}
    cut["depth"][low[1]:, low[0] - 3:low[0] + 4] = np.float32(z)    # a strip of cloth down to the bottom row
    pol = FoldingPolicy(pc, gamma)
    pol.present = obs["gripper_poses"][0][:3].astype(float)
    m_cut = silhouette(cut["depth"], z, gamma, pc["corners"]["close_px"])
    d = pol._regrasp_start(cut, {"mask": m_cut}, 4, "test")
    assert d.name == "move" and d.action["arm"] == 0 and pol.phase == "regrasp_lift"
    np.testing.assert_allclose(d.action["path"][-1], obs["gripper_poses"][0][:3] + [0, 0, rc["lift_m"]], atol=1e-6)
    assert "frame's bottom" in d.note
    d = pol.act(obs, edges)                          # after the lift the cloth ends above the bottom: grasp
    assert d.name == "grasp" and d.phase == "regrasp" and d.action["arm"] == 1
    assert np.linalg.norm(d.action["target"] - w.scene.verts[w.scene.corners[0]]) < cfg["world"]["robot"]["grasp_radius"]
    # still cut off after max_lifts lifts: grasp anyway
    pol = FoldingPolicy(pc, gamma)
    names = []
    for _ in range(rc["max_lifts"] + 1):
        d = pol._regrasp_start(cut, {"mask": m_cut}, 4, "") if not names else pol.act(cut, edges)
        names.append(d.name)
    assert names == ["move"] * rc["max_lifts"] + ["grasp"] and pol.lifts == rc["max_lifts"]
    # no lift that would take the presenting hand above top_px, and none with lift_m 0
    for over in ({"top_px": 10_000}, {"lift_m": 0.0}):
        p2 = dict(pc, regrasp=dict(rc, **over))
        d = FoldingPolicy(p2, gamma)._regrasp_start(cut, {"mask": m_cut}, 4, "")
        assert d.name == "grasp" and d.phase == "regrasp"


def test_a_doubtful_hidden_reading_with_backward_runner_up_is_read_as_backward(world, eval_cfg):
    """policy.follow.min_p: the learned pattern's hidden-vs-backward coin toss becomes a Rotate; a
    confident hidden reading, one whose runner-up is not backward, and min_p null stay hidden."""
    from clothsim.states import FORWARD_HIDDEN, STATE_NAMES

    class Fixed:
        def __init__(self, p):
            self.p = np.asarray(p, np.float32)

        def probabilities(self, depth, z, rows, cols, prob, a):
            return {"left": self.p, "right": self.p}

    w, cfg = world
    obs, edges, gt, z = _frame(w, cfg, _diamond(w))
    gamma = cfg["world"]["labels"]["gamma"]
    pc = dict(eval_cfg["policy"], pattern="learned", locator=dict(eval_cfg["policy"]["locator"], states=[]))
    assert pc["follow"]["min_p"] == 0.55
    cases = [([0, 0.48, 0.02, 0.50, 0], pc, BACKWARD),
             ([0, 0.30, 0.10, 0.60, 0], pc, FORWARD_HIDDEN),
             ([0, 0.10, 0.42, 0.48, 0], pc, FORWARD_HIDDEN),
             ([0, 0.48, 0.02, 0.50, 0], dict(pc, follow=dict(pc["follow"], min_p=None)), FORWARD_HIDDEN)]
    for p, conf, want in cases:
        pol = FoldingPolicy(conf, gamma, state_model=Fixed(p))
        a = analyse(obs["depth"], z, gamma, *edges, conf["corners"])
        pol._learned_states(a, obs["depth"], z, edges)
        assert a["left"].state == a["right"].state == want, (p, STATE_NAMES[a["left"].state])
        assert ("read as backward" in a["left"].reason) == (want == BACKWARD)
    pol = FoldingPolicy(pc, gamma, state_model=Fixed(cases[0][0]))
    d = pol.act(obs, edges)
    assert d.name == "rotate" and "follow.min_p" in d.note
    # the same rule as a function (scripts/lateral_accuracy.py --hidden-min-p scores with it)
    from unfolding.policy import read_state

    assert read_state([0.1, 0.2, 0.3, 0.4, 0.0], 0.55)[0] == 3            # runner-up visible: stays hidden
    assert read_state([0.0, 0.45, 0.0, 0.55, 0.0], 0.55)[0] == 3          # at min_p: stays hidden
    st, note = read_state([0.0, 0.45, 0.01, 0.54, 0.0], 0.55)
    assert st == BACKWARD and "0.54 < follow.min_p" in note
    assert read_state([0.6, 0.4, 0, 0, 0], 0.55)[0] == REAL_CORNER and read_state([0, 0.4, 0, 0.6, 0])[0] == 3


class _SideStates:
    """Stands in for statenet.CornerStateModel: fixed probabilities per side on every frame."""

    def __init__(self, left, right):
        self.p = {"left": np.asarray(left, np.float32), "right": np.asarray(right, np.float32)}

    def probabilities(self, depth, z_ee, rows, cols, prob, analysis):
        return self.p


def _learned_diamond(world, eval_cfg):
    """(obs, edges, gamma, policy cfg) of the flat diamond with the learned pattern, no locator."""
    w, cfg = world
    obs, edges, _, _ = _frame(w, cfg, _diamond(w))
    base = dict(eval_cfg["policy"], pattern="learned", locator=dict(eval_cfg["policy"]["locator"], states=[]))
    return obs, edges, cfg["world"]["labels"]["gamma"], base


def test_an_unsure_reading_is_looked_at_again_after_a_rotate(world, eval_cfg):
    """policy.look_again.min_p: a reading to act on below min_p turns the towel (a Rotate, counted
    against max_rotations) instead of a grasp; once the Rotates are used up it is acted on; a
    confident reading at the other point is acted on first; null acts at once."""
    Fixed = lambda left, right: _SideStates([left, 1 - left, 0, 0, 0], [right, 1 - right, 0, 0, 0])
    obs, edges, gamma, base = _learned_diamond(world, eval_cfg)
    assert base["look_again"]["min_p"] is None               # off by default
    on = dict(base, look_again={"min_p": 0.8, "rank": "confidence"})
    d = FoldingPolicy(base, gamma, state_model=Fixed(0.6, 0.6)).act(obs, edges)
    assert d.name == "grasp", d.note                          # null: the unsure reading is acted on
    assert d.analysis["left"].probs == [0.6, 0.4, 0.0, 0.0, 0.0]        # kept for the step records
    assert d.analysis["left"].geometric == REAL_CORNER and "geometric: real_corner" in d.note
    pol = FoldingPolicy(on, gamma, state_model=Fixed(0.6, 0.6))
    for k in range(int(on["max_rotations"])):
        d = pol.act(obs, edges)
        assert d.name == "rotate" and "0.60 < look_again.min_p" in d.note, d.note
        assert pol.rotations == k + 1
    d = pol.act(obs, edges)
    assert d.name == "grasp", d.note                          # no Rotate left: act on it
    for left, right, side in ((0.6, 0.95, "right"), (0.95, 0.6, "left")):
        d = FoldingPolicy(on, gamma, state_model=Fixed(left, right)).act(obs, edges)
        assert (d.name, d.side) == ("grasp", side), d.note    # the confident point goes first
    d = FoldingPolicy(on, gamma, state_model=Fixed(0.85, 0.9)).act(obs, edges)
    assert d.name == "grasp", d.note                          # both at least min_p
    for bad in (0.0, 1.5, "high"):
        with pytest.raises(ValueError, match="look_again.min_p"):
            FoldingPolicy(dict(base, look_again={"min_p": bad, "rank": "confidence"}), gamma)
    with pytest.raises(ValueError, match="look_again.rank must be confidence or action, got 'p'"):
        FoldingPolicy(dict(base, look_again={"min_p": 0.8, "rank": "p"}), gamma)


def test_look_again_rotate_deg_turns_the_look_again_rotate_only(world, eval_cfg):
    """policy.look_again.rotate_deg: the look-again Rotate turns by it (null: rotate_deg, 180), and
    a bad angle is refused naming the key."""
    Fixed = lambda left, right: _SideStates([left, 1 - left, 0, 0, 0], [right, 1 - right, 0, 0, 0])
    obs, edges, gamma, base = _learned_diamond(world, eval_cfg)
    assert base["look_again"]["rotate_deg"] is None           # off by default: the Rotate's own angle
    for deg, want in ((None, float(base["rotate_deg"])), (90.0, 90.0), (-90, -90.0)):
        la = dict(base["look_again"], min_p=0.8, rank="confidence", rotate_deg=deg)
        d = FoldingPolicy(dict(base, look_again=la), gamma, state_model=Fixed(0.6, 0.6)).act(obs, edges)
        assert d.name == "rotate" and "look_again.min_p" in d.note, d.note
        assert float(d.action["angle"][0]) == pytest.approx(np.radians(want))
    assert float(base["rotate_deg"]) == 180.0
    for bad in (0, 270, "quarter", True, float("nan")):
        la = dict(base["look_again"], min_p=0.8, rotate_deg=bad)
        with pytest.raises(ValueError, match="policy.look_again.rotate_deg must be null"):
            FoldingPolicy(dict(base, look_again=la), gamma)


def test_look_again_rank_action_keeps_a_corner_to_grasp_before_a_confident_hidden_reading(world, eval_cfg):
    """policy.look_again.rank: with "confidence" a confident hidden reading (a Follow-Edge) goes
    before an unsure real corner; with "action" the corner still ranks first, so the towel turns
    and is looked at again; between two corners to grasp, the confident one goes first either way.
    (A learned visible reading needs a fold to grasp behind, which the flat diamond lacks.)"""
    def probs(state, p):
        v = np.full(5, (1 - p) / 4, np.float32)
        v[state] = p
        return v

    Fixed = lambda left, right: _SideStates(probs(*left), probs(*right))
    obs, edges, gamma, base = _learned_diamond(world, eval_cfg)
    assert base["look_again"]["rank"] == "confidence"          # as tried at 0.8
    conf = dict(base, look_again={"min_p": 0.8, "rank": "confidence"})
    act = dict(base, look_again={"min_p": 0.8, "rank": "action"})
    for left, right, unsure in (((REAL_CORNER, 0.6), (FORWARD_HIDDEN, 0.95), "left"),
                                ((FORWARD_HIDDEN, 0.95), (REAL_CORNER, 0.6), "right")):
        d = FoldingPolicy(conf, gamma, state_model=Fixed(left, right)).act(obs, edges)
        assert d.name == "follow_edge" and d.side != unsure, d.note
        d = FoldingPolicy(act, gamma, state_model=Fixed(left, right)).act(obs, edges)
        assert (d.name, d.side) == ("rotate", unsure) and "look_again.min_p" in d.note, d.note
    # two corners to grasp: the confident one goes first under either rank
    for cfg_ in (conf, act):
        d = FoldingPolicy(cfg_, gamma, state_model=Fixed((REAL_CORNER, 0.6), (REAL_CORNER, 0.95))).act(obs, edges)
        assert (d.name, d.side) == ("grasp", "right"), d.note
    # min_p null: the two ranks act alike (the pattern's priority alone)
    for rank in ("confidence", "action"):
        off = dict(base, look_again={"min_p": None, "rank": rank})
        d = FoldingPolicy(off, gamma, state_model=Fixed((REAL_CORNER, 0.6), (FORWARD_HIDDEN, 0.95))).act(obs, edges)
        assert (d.name, d.side) == ("grasp", "left"), d.note


@pytest.mark.parametrize("max_rejects", [2, None])
def test_rejected_spreads_lead_to_a_regrasp_after_max_rejects(world, eval_cfg, max_rejects):
    """A spread the after-Unfold check rejects restarts with a Shake; after verify.max_rejects
    of them the restart regrasps the lowest point instead (the same hanging shape would give the
    same grasp again); null keeps shaking."""
    w, cfg = world
    obs, edges, _, _ = _frame(w, cfg, _diamond(w))    # hanging from a corner: not spread
    pc = eval_cfg["policy"]
    pc["verify"]["max_rejects"] = max_rejects
    pol = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"])
    got = []
    for _ in range(2):
        pol.phase = "verify"
        obs["grippers_closed"] = np.array([1, 1], np.int8)
        d = pol.act(obs, edges)
        assert d.name == "release" and d.note.startswith("not unfolded") and set(d.checks) == {"fill", "physical", "overhang_px", "symmetry", "span_m", "span_symmetry"}
        obs["grippers_closed"] = np.array([1, 0], np.int8)
        assert pol.act(obs, edges).name == "move"          # the free hand leaves the view
        d = pol.act(obs, edges)
        got.append((d.name, d.phase))
    if max_rejects is None:
        assert got == [("shake", "restart"), ("shake", "restart")]
    else:
        assert got == [("shake", "restart"), ("grasp", "regrasp")]
        low = w.scene.verts[w.scene.corners[0]]
        assert d.action["arm"] == 1 and np.linalg.norm(d.action["target"] - low) < cfg["world"]["robot"]["grasp_radius"]
        assert pol.rejects == 2 and pol.phase == "regrasp_check"


class _FakeHough:
    """Stands in for forests.towel.HoughCorner: a fixed answer per side."""

    def __init__(self, answers):
        self.answers = answers

    def predict(self, depth, z_ee, side):
        p, rc = self.answers[side]
        return p, rc, None


def test_hough_planner_grasps_a_seen_corner_turns_otherwise_and_restarts_after_a_full_turn(world, eval_cfg):
    from unfolding.hough import HoughPolicy

    w, cfg = world
    obs, _, gt, _ = _frame(w, cfg, _diamond(w))
    pc, gamma = eval_cfg["policy"], cfg["world"]["labels"]["gamma"]
    u, v = gt["corner_pixels"][1]
    seen = HoughPolicy(pc, gamma, _FakeHough({"left": (0.9, (v, u)), "right": (0.2, (0.0, 0.0))}))
    d = seen.act(obs, None)
    assert d.name == "grasp" and d.action["arm"] == 1 and d.side == "left"
    err = np.linalg.norm(d.action["target"] - w.scene.verts[w.scene.corners[1]])
    assert err < cfg["world"]["robot"]["grasp_radius"], err
    hidden = HoughPolicy(pc, gamma, _FakeHough({s: (0.1, (0.0, 0.0)) for s in ("left", "right")}))
    n = int(pc["hough"]["max_turn_deg"] // pc["hough"]["rotate_deg"])
    for _ in range(n):
        d = hidden.act(obs, None)
        assert d.name == "rotate" and d.action["angle"][0] == pytest.approx(np.radians(pc["hough"]["rotate_deg"]))
    d = hidden.act(obs, None)                     # a full turn without seeing it: regrasp the lowest point
    assert d.name == "grasp" and d.phase == "regrasp"


def test_outcome_scores_coverage_and_adjacent_corners(world):
    w, cfg = world
    sc = w.scene
    T = look_at([0, -0.8, 0.8], [0, 0, 0.8])
    s = cfg["world"]["success"]
    sc.set_vertex_positions(_diamond(w))
    c = sc.corners
    flat = outcome(sc, [[c[2]], [c[1]]], T, s)
    assert flat["coverage"] == pytest.approx(1.0, abs=0.03)
    assert flat["held_corners"] == [2, 1] and flat["adjacent_corners"] and flat["unfolded"]
    assert not outcome(sc, [[c[2]], [c[0]]], T, s)["adjacent_corners"]     # opposite corners
    assert not outcome(sc, [[c[2]], []], T, s)["unfolded"]
    pos, flap = _fold(_diamond(w), sc, 1, 0.2, 0.02)
    sc.set_vertex_positions(pos)
    folded = outcome(sc, [[c[2]], [c[1]]], T, s)
    assert folded["coverage"] < 0.9 and not folded["unfolded"]


def test_wilson_interval():
    p, lo, hi = wilson(10, 20)
    assert p == 0.5 and lo == pytest.approx(0.2993, abs=1e-3) and hi == pytest.approx(0.7007, abs=1e-3)
    p, lo, hi = wilson(20, 20)
    assert p == 1.0 and hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-3)
    assert np.isnan(wilson(0, 0)[0])
    # the interval always contains the rate: error bars lo = p - a, hi = b - p are never negative
    # (at 0/11 the computed bound was 2.8e-17 above the rate and the demo's plot stopped)
    for n in range(1, 301):
        for k in range(n + 1):
            p, lo, hi = wilson(k, n)
            assert 0.0 <= lo <= p <= hi <= 1.0, (k, n)
        assert wilson(0, n)[1] == 0.0 and wilson(n, n)[2] == 1.0


def test_success_plot_draws_rates_at_0_and_100_percent(tmp_path, eval_cfg, monkeypatch):
    """Bars at 0 % and 100 % get one-sided error bars that stay inside 0..100 (matplotlib refuses
    negative ones)."""
    import matplotlib.axes

    from unfolding.report import plot

    bars, draw = [], matplotlib.axes.Axes.bar

    def bar(self, x, height, *a, **k):
        bars.append((list(height), [list(e) for e in k["yerr"]]))
        return draw(self, x, height, *a, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "bar", bar)
    s = {f"{c}/own": {"cloth": c, "method": "own", "attempts": 11, "unfolding": wilson(k, 11),
                      "step_accuracy": wilson(k, 11)} for c, k in (("a", 0), ("b", 11))}
    plot(s, eval_cfg, tmp_path / "u.png")
    assert (tmp_path / "u.png").stat().st_size > 0
    assert len(bars) == 2                                   # one call per panel
    for heights, (lo, hi) in bars:
        assert heights == [0.0, 100.0]
        assert lo[0] == 0.0 and hi[1] == 0.0 and hi[0] > 0 and lo[1] > 0
        assert all(e >= 0 for e in lo + hi)


def _attempt_record(cloth, seed, unfolded, fp):
    """A minimal attempts.jsonl line as episodes.run_attempt writes it (one judged step)."""
    step = {"phase": "analyse", "action": "grasp", "judged": ["left"], "pred": {"left": 0}, "true": {"left": 0},
            "correct": True, "ok": True}
    return {"seed": seed, "method": "own", "cloth": cloth, "declared_done": unfolded, "error": None, "actions": 3,
            "steps": [step], "held_corners": [0, 1], "adjacent_corners": unfolded, "coverage": 0.95 if unfolded else 0.5,
            "unfolded": unfolded, "classified_steps": 1, "correct_steps": 1, "correct_all_steps": True,
            "hidden_seen": False, "fingerprint": fp}


def test_step_record_keeps_where_each_point_sits_in_the_state_rule():
    """An analysed step records each lateral point's reference corner, g and distance to the
    diagonal corner (None where the rule stopped before it: no NaN in the JSON); with the learned
    pattern, also both points' state probabilities and the geometric reading they replaced."""
    from unfolding.corners import Lateral
    from unfolding.episodes import step_record
    from unfolding.policy import Decision

    a = {"left": Lateral("left", (1, 2), state=REAL_CORNER), "right": Lateral("right", (9, 2), state=4)}
    gt = {"left": {"state": REAL_CORNER, "corner": 1, "g": 0.01234567, "diag_m": 0.34},
          "right": {"state": 4, "corner": -1, "g": float("nan")}}      # held point not a corner
    rec = step_record(Decision(None, "grasp", "analyse", a, "left"), {"ground_truth": gt})
    assert rec["ref"] == {"left": {"corner": 1, "g": 0.0123, "diag_m": 0.34, "ray_behind_m": None},
                          "right": {"corner": -1, "g": None, "diag_m": None, "ray_behind_m": None}}
    hid = dict(gt, left={"state": FORWARD_HIDDEN, "corner": 1, "g": 0.2, "diag_m": 0.3, "ray_behind_m": 0.0078912})
    assert step_record(Decision(None, "grasp", "analyse", a, "left"), {"ground_truth": hid})["ref"]["left"] == \
        {"corner": 1, "g": 0.2, "diag_m": 0.3, "ray_behind_m": 0.0079}
    assert rec["judged"] == ["left"] and rec["correct"] is True
    assert "probs" not in rec and "geometric" not in rec       # the geometric pattern: no probabilities
    json.loads(json.dumps(rec, allow_nan=False))
    for s, st in (("left", REAL_CORNER), ("right", 4)):     # the learned pattern: both points' outputs
        a[s].probs, a[s].geometric = [0.7, 0.1, 0.1, 0.05, 0.05] if s == "left" else [0, 0, 0, 0, 1.0], BACKWARD
    rec = step_record(Decision(None, "grasp", "analyse", a, "left"), {"ground_truth": gt})
    assert rec["probs"] == {"left": [0.7, 0.1, 0.1, 0.05, 0.05], "right": [0, 0, 0, 0, 1.0]}
    assert rec["geometric"] == {"left": BACKWARD, "right": BACKWARD}
    assert "present" not in rec                                 # no corner locator ran
    json.loads(json.dumps(rec, allow_nan=False))
    a["left"].present, a["right"].present = 0.97, 0.12
    rec = step_record(Decision(None, "grasp", "analyse", a, "left"), {"ground_truth": gt})
    assert rec["present"] == {"left": 0.97, "right": 0.12}


def test_summary_splits_steps_into_the_acted_point_and_the_other():
    """Per step, the lateral point whose reading chose the action is scored apart from the other
    one; a step with no side (a regrasp) counts in neither, an unjudged point in neither."""
    def step(side, pred, true):
        judged = [s for s in ("left", "right") if true[s] != 4]
        return {"phase": "analyse", "action": "grasp", "side": side, "pred": pred, "true": true, "judged": judged,
                "correct": all(pred[s] == true[s] for s in judged)}

    rec = _attempt_record("c", 1, True, "fp")
    rec["steps"] = [step("left", {"left": 0, "right": 4}, {"left": 0, "right": 2}),   # acted right, other wrong
                    step("right", {"left": 1, "right": 3}, {"left": 1, "right": 1}),  # acted wrong, other right
                    step("left", {"left": 0, "right": 2}, {"left": 0, "right": 4}),   # the other is not judged
                    step(None, {"left": 0, "right": 0}, {"left": 0, "right": 1})]     # no side: neither
    s = summarise([rec])["c/own"]
    assert (s["acted_correct"], s["acted_judged"]) == (2, 3)
    assert (s["other_correct"], s["other_judged"]) == (1, 2)
    assert (s["points_correct"], s["points_judged"]) == (4, 7)   # the sideless step adds 1 of 2


def test_summary_scores_each_attempts_first_classified_step():
    """The first step with a judged point counts once per attempt (a Wait before it is skipped);
    an attempt with no judged step counts in neither the numerator nor the denominator."""
    def step(action, correct):
        return {"phase": "analyse", "action": action, "side": None, "pred": {}, "true": {}, "judged": [],
                "correct": correct}

    recs = [_attempt_record("c", s, True, "fp") for s in (1, 2, 3)]
    recs[0]["steps"] = [step("wait", None), step("grasp", False), step("grasp", True)]   # first judged: wrong
    recs[1]["steps"] = [step("grasp", True), step("rotate", False)]                      # first judged: right
    recs[2]["steps"] = [step("wait", None)]                                              # none judged
    s = summarise(recs)["c/own"]
    assert (s["first_correct"], s["first_judged"]) == (1, 2)


def test_summary_splits_steps_by_the_waits_before_their_frame():
    """A judged step counts under the number of Waits just before it; any other action resets the
    count, and a step with nothing judged counts nowhere."""
    def step(action, correct):
        return {"phase": "analyse", "action": action, "side": None, "pred": {}, "true": {}, "judged": [],
                "correct": correct}

    recs = [_attempt_record("c", s, True, "fp") for s in (1, 2)]
    recs[0]["steps"] = [step("wait", None), step("wait", None), step("grasp", False),    # 2 Waits: wrong
                        step("grasp", True), step("rotate", None), step("grasp", True)]  # 0, 0: right
    recs[1]["steps"] = [step("wait", None), step("grasp", True), step("wait", None), step("wait", None),
                        step("rotate", True)]                                            # 1: right, 2: right
    s = summarise(recs)["c/own"]
    assert s["steps_by_waits"] == {"0": [2, 2], "1": [1, 1], "2": [1, 2]}
    assert list(s["steps_by_waits"]) == ["0", "1", "2"]


def test_failed_attempts_are_split_by_how_they_ended():
    """Each attempt that did not unfold counts under one ending: the Env's stop (step limit or drop,
    told apart by world.env.max_steps), a simulation error, or a "done" the ground truth refused and
    why; an unfolded attempt counts in none."""
    from unfolding.report import ending, failed_endings

    def rec(seed, done=False, held=(0, 1), adjacent=False, unfolded=False, actions=30, error=None):
        r = _attempt_record("b", seed, unfolded, "fp")
        r.update(declared_done=done, held_corners=list(held), adjacent_corners=adjacent, actions=actions, error=error)
        return r

    recs = [rec(1, done=True, held=(0, 1), adjacent=True, unfolded=True, actions=5),   # unfolded
            rec(2, actions=30), rec(3, actions=31),                                  # step limit twice
            rec(4, actions=7),                                                       # dropped
            rec(5, actions=4, error="mj_step: unstable"),
            rec(6, done=True, held=(3, -1)), rec(7, done=True, held=(-1, -1)),       # a hand off every corner
            rec(8, done=True, held=(0, 2)),                                          # opposite corners
            rec(9, done=True, held=(0, 1), adjacent=True)]                           # coverage short
    assert [ending(r) for r in recs] == ["unfolded", "undeclared", "undeclared", "undeclared", "error",
                                         "done_off_corner", "done_off_corner", "done_not_adjacent",
                                         "done_short_coverage"]
    s = summarise(recs)["b/own"]
    assert s["endings"] == {"error": 1, "done_off_corner": 2, "done_not_adjacent": 1, "done_short_coverage": 1}
    assert s["undeclared_actions"] == [30, 31, 7]
    text = failed_endings({"b/own": s}, {"world": {"env": {"max_steps": 30}}})
    assert text.splitlines()[1] == ("  b/own: 8 of 9: step limit 2; dropped 1; done off a corner 2; "
                                    "done, corners not adjacent 1; done, coverage short 1; simulation error 1")
    assert "dropped" not in failed_endings({"b/own": s}, {"world": {"env": {"max_steps": 7}}}).splitlines()[1]
    s0 = summarise(recs[:1])["b/own"]
    assert failed_endings({"b/own": s0}, {"world": {"env": {"max_steps": 30}}}).splitlines()[1] == "  b/own: 0 of 1"


def test_summary_gives_the_wall_time_of_the_attempts_that_kept_one(eval_cfg):
    """wall_s (seconds in the worker) is averaged over the records that have it; records from
    before it was kept count as untimed, and a run with none prints no wall-time line."""
    from unfolding.report import tables

    recs = [_attempt_record("c", s, True, "fp") for s in (1, 2, 3)]
    recs[0]["wall_s"], recs[1]["wall_s"] = 10.0, 20.0
    s = summarise(recs)
    assert s["c/own"]["wall_s_mean"] == 15.0 and s["c/own"]["wall_s_attempts"] == 2
    assert "  c/own: 15.0 (2/3)" in tables(s, eval_cfg).splitlines()
    plain = summarise([_attempt_record("c", 1, True, "fp")])
    assert plain["c/own"]["wall_s_mean"] is None and "wall time" not in tables(plain, eval_cfg)


def test_report_merges_runs_counting_each_seed_once(tmp_path, capsys):
    """python -m unfolding.report: a cache holds the lines of older runs beside the new ones and
    two folders may share seeds; each (cloth, method, seed) counts once (the last line), a
    fingerprint filter keeps one run's lines, and the mix is reported."""
    import json

    from unfolding.report import load_attempts, main

    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    lines = [_attempt_record("b", s, False, "old") for s in (1, 2)] + \
        [_attempt_record("b", s, True, "new") for s in (1, 2, 3)]
    (one / "attempts.jsonl").write_text("\n".join(json.dumps(r) for r in lines) + '\n{"seed": 4, "cut')
    (two / "attempts.jsonl").write_text(json.dumps(_attempt_record("c", 7, True, "new")) + "\n")
    results, notes = load_attempts([one / "attempts.jsonl", two / "attempts.jsonl"])
    assert sorted((r["cloth"], r["seed"], r["unfolded"]) for r in results) == \
        [("b", 1, True), ("b", 2, True), ("b", 3, True), ("c", 7, True)]
    assert any("2 attempt(s) run again" in n for n in notes)    # (and the cut last line is dropped)
    assert not any("mixes" in n for n in notes)          # the old lines were all replaced
    # without the later lines the old run's attempts stay, and the mix is named
    (one / "attempts.jsonl").write_text("\n".join(json.dumps(r) for r in lines[:2] + lines[4:]) + "\n")
    results, notes = load_attempts([one / "attempts.jsonl"])
    assert len(results) == 3 and any("b/own mixes 2 fingerprints" in n for n in notes)
    results, notes = load_attempts([one / "attempts.jsonl"], ["new"])
    assert [r["seed"] for r in results] == [3] and any("2 attempt(s) made under other" in n for n in notes)

    main([str(one), str(two), "--to", str(tmp_path / "merged")])
    out = capsys.readouterr()
    assert "b/own mixes 2 fingerprints" in out.err
    csv_rows = (tmp_path / "merged" / "attempts.csv").read_text().splitlines()
    assert len(csv_rows) == 1 + 4 and (tmp_path / "merged" / "tables12.txt").is_file()
    with pytest.raises(SystemExit):                       # several folders need --to
        main([str(one), str(two)])
    with pytest.raises(SystemExit, match="does not exist"):
        main([str(tmp_path / "nowhere")])
    with pytest.raises(SystemExit, match="no attempts"):
        main([str(one), "--fingerprint", "other"])
    (two / "attempts.jsonl").write_text('{"seed": 1}\n')
    with pytest.raises(SystemExit, match="not an attempt record"):
        main([str(two)])
    (two / "attempts.jsonl").write_text('{"seed": 1, "cut\n' + json.dumps(_attempt_record("c", 7, True, "new")) + "\n")
    with pytest.raises(SystemExit, match="line 1 is not JSON"):   # only a last line may be cut
        main([str(two)])


def test_controller_rejects_bad_frames():
    good = {"depth": np.full((424, 512), 0.8, np.float32), "intrinsics": np.eye(3), "extrinsics": np.eye(4),
            "gripper_poses": np.zeros((2, 7)), "grippers_closed": np.array([1, 0])}
    good["depth"][:10] = 0.0                       # zeros are missing pixels: fine
    check_observation(good)
    bad = [({"depth": good["depth"].astype(np.int32)}, TypeError, "float"),
           ({"depth": good["depth"][None]}, ValueError, "2D"),
           ({"depth": np.where(np.eye(424, 512) > 0, np.nan, 0.8).astype(np.float32)}, ValueError, "NaN/inf"),
           ({"depth": np.full((424, 512), -1.0, np.float32)}, ValueError, "negative"),
           ({"extrinsics": np.eye(3)}, ValueError, "extrinsics"),
           ({"grippers_closed": np.array([0, 0])}, ValueError, "neither gripper"),
           ({"intrinsics": np.diag([0.0, 1.0, 1.0])}, ValueError, "focal lengths"),
           ({"intrinsics": np.full((3, 3), "x")}, TypeError, "intrinsics must be a numeric"),
           ({"extrinsics": 2 * np.eye(4)}, ValueError, "rigid"),
           ({"extrinsics": np.vstack([np.eye(4)[:3], [0, 0, 1, 1]])}, ValueError, "rigid"),
           ({"settled": np.array([2])}, ValueError, "settled must be one flag"),
           ({"settled": np.array([1, 1])}, ValueError, "settled must be one flag")]
    check_observation({**good, "settled": np.array([0], np.int8)})
    for change, exc, msg in bad:
        with pytest.raises(exc, match=msg):
            check_observation({**good, **change})
    with pytest.raises(KeyError, match="lacks"):
        check_observation({k: v for k, v in good.items() if k != "intrinsics"})


def test_controller_needs_its_models(tmp_path, eval_cfg):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        Controller(models={"own": tmp_path / "missing.onnx"}, method="own", policy=eval_cfg["policy"],
                   beta=eval_cfg["beta"], threshold=eval_cfg["threshold"])
    with pytest.raises(ValueError, match="method must be one of"):
        Controller(models={}, method="oracle", policy=eval_cfg["policy"], beta=eval_cfg["beta"],
                   threshold=eval_cfg["threshold"])
    # a model the method needs is named before any file is read
    with pytest.raises(ValueError, match=r"needs \['models.global'\]"):
        Controller(models={"local": tmp_path / "local.onnx"}, method="fused", policy=eval_cfg["policy"],
                   beta=eval_cfg["beta"], threshold=eval_cfg["threshold"])
    with pytest.raises(ValueError, match="gamma must be"):
        OracleController(policy=eval_cfg["policy"], gamma=float("nan"), models=eval_cfg["models"])
    ctl = OracleController.from_config(eval_cfg)
    obs = {"depth": np.full((424, 512), 0.8, np.float32), "intrinsics": np.eye(3), "extrinsics": np.eye(4),
           "gripper_poses": np.zeros((2, 7)), "grippers_closed": np.array([1, 0])}
    with pytest.raises(ValueError, match="needs labels"):
        ctl.act(obs)
    for labels in (np.ones((424, 512), bool), np.full((424, 512), 3, np.uint8), np.zeros((424, 512), np.float32)):
        with pytest.raises(ValueError, match="integer codes"):
            ctl.act(obs, labels=labels)


def test_cached_attempts_are_keyed_by_config_and_models(tmp_path, eval_cfg):
    from unfolding.episodes import fingerprint

    c = dict(eval_cfg)
    a = fingerprint(c)
    # how the attempts are run (workers, output folder) is not what they depend on
    assert a == fingerprint({**c, "episodes": {**c["episodes"], "workers": 7}, "out": str(tmp_path)})
    pol = {**c["policy"], "max_rotations": c["policy"]["max_rotations"] + 1}
    assert fingerprint({**c, "policy": pol}) != a
    own, loc = tmp_path / "own.onnx", tmp_path / "local.onnx"
    own.write_bytes(b"x")
    loc.write_bytes(b"x")
    c = {**c, "models": {**c["models"], "own": str(own), "local": str(loc)}}
    b, b_fused = fingerprint(c, "own"), fingerprint(c, "fused")
    own.write_bytes(b"yy")                     # a retrained model: its cached attempts are stale
    assert fingerprint(c, "own") != b
    assert fingerprint(c, "fused") == b_fused  # ... and only its own
    loc.write_bytes(b"zzz")
    assert fingerprint(c, "fused") != b_fused
    # the same content under a new time (a fresh clone, a copy) is the same model
    b = fingerprint(c, "own")
    os.utime(own, ns=(own.stat().st_atime_ns, own.stat().st_mtime_ns + 10 ** 10))
    assert fingerprint(c, "own") == b


def test_the_modules_left_out_of_the_fingerprint_are_not_run_by_an_attempt():
    """The cache fingerprint leaves out modules no attempt runs (editing them keeps a long
    protocol's cached attempts); a worker's imports, its Env, controllers and policy, reach none."""
    import subprocess
    import sys

    from unfolding.episodes import CLOTHSIM_NOT_IN_ATTEMPTS, NOT_IN_ATTEMPTS

    left_out = [f"clothsim.{f[:-3]}" for f in CLOTHSIM_NOT_IN_ATTEMPTS] + [f"unfolding.{f[:-3]}" for f in NOT_IN_ATTEMPTS]
    code = ("import sys, unfolding, clothsim.env, unfolding.controller, unfolding.policy, unfolding.corners, "
            "unfolding.statenet, unfolding.episodes, edgenet.runtime; print(' '.join(sorted(sys.modules)))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "osmesa")})
    assert p.returncode == 0, p.stderr
    loaded = set(p.stdout.split())
    assert "clothsim.env" in loaded and "unfolding.policy" in loaded
    assert not loaded & set(left_out), sorted(loaded & set(left_out))


def test_cached_attempts_survive_a_cut_last_line(tmp_path, eval_cfg, monkeypatch):
    """A run killed mid-write leaves a cut line; the rerun keeps the whole records, does not redo
    them, and its own appends start on a new line."""
    import json

    from unfolding import episodes

    cfg = dict(eval_cfg)
    fp = episodes.fingerprint(cfg, "oracle")
    cache = tmp_path / "attempts.jsonl"
    rec = lambda seed: {"cloth": "train", "method": "oracle", "seed": seed, "fingerprint": fp, "coverage": 0.5}
    cache.write_text(json.dumps(rec(1)) + "\n" + json.dumps(rec(2))[:20])
    ran = []

    class InProcessPool:  # runs the tasks in this process, in order
        def __init__(self, *a, **k): pass
        def __enter__(self): return self
        def __exit__(self, *a): return False
        def imap_unordered(self, fn, tasks):
            for t in tasks:
                ran.append(t[2])
                yield {**rec(t[2]), "coverage": 0.9}

    class Ctx:
        Pool = InProcessPool

    monkeypatch.setattr("multiprocessing.get_context", lambda kind: Ctx)
    out = episodes.run_attempts(cfg, [("train", "oracle", 1, False), ("train", "oracle", 2, False)], 1, cache)
    assert ran == [2]                           # seed 1 came from the cache, the cut seed 2 was redone
    assert sorted(r["seed"] for r in out) == [1, 2]
    rows = [json.loads(l) for l in cache.read_text().splitlines()]
    assert [r["seed"] for r in rows] == [1, 2] and rows[1]["coverage"] == 0.9


@pytest.mark.slow
def test_closed_loop_attempt_is_reproducible_and_resumes_from_its_cache(tmp_path, eval_cfg):
    """One attempt of the real protocol through the worker pool; the same seed computed again
    gives the same attempt; a rerun with the cache reads it instead of simulating."""
    from unfolding.episodes import run_attempts

    c = eval_cfg
    c["episode_cloths"]["train"]["grid"] = [13, 9]
    c["world"]["robot"]["patch_radius"] = 0.06
    c["world"]["env"]["max_steps"] = 8
    cache = tmp_path / "attempts.jsonl"
    r1 = run_attempts(c, [("train", "oracle", 100000, False)], 1, cache)
    assert len(r1) == 1 and len(cache.read_text().splitlines()) == 1
    r = r1[0]
    assert r["method"] == "oracle" and 1 <= r["actions"] <= 8 and r["wall_s"] > 0
    assert r["unfolded"] == (r["adjacent_corners"] and r["coverage"] >= c["world"]["success"]["min_coverage"])
    assert r["classified_steps"] >= 1 and r["steps"][0]["phase"] == "analyse"
    # the same seed in this process, observed as the scoring scripts observe it (grasp_miss.py):
    # the observer sees each decision before its action is sent, and then that action's info
    from unfolding import episodes
    from unfolding.episodes import run_attempt

    seen, infos = [], []

    def observer(obs, info, decision):
        seen.append((decision.name, "ground_truth" in info))
        return infos.append

    episodes._worker_init(c)
    try:
        again = run_attempt(episodes._env("train"), episodes._controller("oracle"), 100000, observer=observer)
    finally:
        episodes._W.clear()
    assert [s["action"] for s in again["steps"]] == [s["action"] for s in r["steps"]]
    acted = [s for s in again["steps"] if s["action"] != "done"]
    assert len(seen) == len(infos) == len(acted) and all(gt for _, gt in seen)
    assert [i["message"] for i in infos] == [s["message"] for s in acted]
    assert again["coverage"] == pytest.approx(r["coverage"]) and again["held_corners"] == r["held_corners"]
    cache.write_text(cache.read_text().replace('"coverage": ', '"coverage": 0.0, "was": '))  # mark it
    r2 = run_attempts(c, [("train", "oracle", 100000, False)], 1, cache)
    assert r2[0]["coverage"] == 0.0            # read from the cache, not simulated again
    s = summarise(r2)["train/oracle"]
    assert s["attempts"] == 1 and s["unfolded"] == int(r["unfolded"])
    # the after-Unfold check's record keeps what it measured (this seed's 8 steps reach one)
    verify = [st for st in r["steps"] if st["phase"] == "verify"]
    assert verify and all(set(st["checks"]) == {"fill", "physical", "overhang_px", "symmetry", "span_m",
                                                 "span_symmetry"} for st in verify)


def test_verify_threshold_sweep_counts_false_accepts_and_rejects(tmp_path):
    """scripts/verify_thresholds.py: each verify step is judged against the mesh's state at that
    moment (the step before it); old records are read from the note, new ones from checks."""
    import subprocess
    import sys

    def step(phase, unfolded=None, checks=None, note=""):
        s = {"phase": phase, "action": "x", "note": note}
        if unfolded is not None:
            s["after"] = {"unfolded": unfolded, "coverage": 0.95 if unfolded else 0.85, "held_corners": [0, 1]}
        if checks is not None:
            s["checks"] = checks
        return s

    recs = [  # seed 1: a spread that is not unfolded (fill 0.89), then one that is (fill 0.95)
        {"cloth": "train", "method": "own", "seed": 1, "steps": [
            step("unfold", False), step("verify", False, {"fill": 0.89, "physical": 0.6, "overhang_px": [2, 3], "symmetry": 0.8,
                                                   "span_m": 0.21}),
            step("unfold", True), step("verify", None, {"fill": 0.95, "physical": 0.4, "overhang_px": [20, 1]})]},
        {"cloth": "train", "method": "own", "seed": 2, "steps": [
            step("unfold", True),
            step("verify", None, note="fill 0.93 (>= 0.85), outline physical 0.80 (>= 0.7), overhang 4/5 px (<= 14)")]},
        {"cloth": "a", "method": "own", "seed": 3, "steps": [   # not the training towel: not read
            step("unfold", False), step("verify", None, {"fill": 0.99, "physical": 1.0, "overhang_px": [0, 0]})]},
    ]
    f = tmp_path / "attempts.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in recs))
    r = subprocess.run([sys.executable, "scripts/verify_thresholds.py", str(f), "--fill", "0.85", "0.9",
                        "--physical", "0", "0.5", "--overhang", "14", "--symmetry", "0", "0.9",
                        "--taper", "0.85", "0.75", "--span-ref", "0.42"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0].startswith("3 verify steps (2 unfolded, 1 not)")
    assert "2 steps were recorded before symmetry was measured" in lines[1]
    got = {tuple(float(v) for v in ln.split()[:4]) + tuple(ln.split()[4:6]): (int(ln.split()[6]), int(ln.split()[9]))
           for ln in lines[lines.index(next(ln for ln in lines if ln.lstrip().startswith("min_fill"))) + 1:]}
    assert "2 steps were recorded before the hands' span was measured" in lines[2]
    assert {k[5] for k in got} == {"-", "0.42"}
    span = {k[:4]: v for k, v in got.items() if k[4] == "-" and k[5] == "0.42"}
    taper = {k[:4]: v for k, v in got.items() if k[4] == "0.85/0.75" and k[5] == "-"}
    got = {k[:4]: v for k, v in got.items() if k[4] == "-" and k[5] == "-"}
    # at a 0.42 m span, seed 1's first spread (IoU 0.8 between hands 0.21 m apart) measures
    # 1 - 0.2 * 0.21 / 0.42 = 0.9 and passes min_sym 0.9; seed 2's old note has no span: rejected
    assert span[(0.85, 0.0, 14.0, 0.9)] == (1, 2) and span[(0.85, 0.0, 14.0, 0.0)] == got[(0.85, 0.0, 14.0, 0.0)]
    # the taper branch (fill >= 0.85 with symmetry >= 0.75) accepts seed 1's first spread at min_fill 0.9
    assert taper[(0.9, 0.0, 14.0, 0.0)] == (1, 1) and got[(0.9, 0.0, 14.0, 0.0)] == (0, 1)
    # fill 0.85: seed 1's first spread passes (false accept); its second hangs 20 px past a hand
    assert got[(0.85, 0.0, 14.0, 0.0)] == (1, 1)
    # seed 1's first step has symmetry 0.8: min_sym 0.9 rejects it; seed 2's note has none: rejected
    assert got[(0.85, 0.0, 14.0, 0.9)] == (0, 2)
    assert got[(0.9, 0.5, 14.0, 0.0)] == (0, 1)      # seed 2 (physical 0.80) passes; seed 1's second fails anyway
    assert got[(0.85, 0.5, 14.0, 0.0)] == (1, 1)
    bad = subprocess.run([sys.executable, "scripts/verify_thresholds.py", str(tmp_path / "none.jsonl")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "none.jsonl" in bad.stderr
    other_cloths = subprocess.run([sys.executable, "scripts/verify_thresholds.py", str(f), "--cloths", "d"],
                                  capture_output=True, text=True)   # records exist, of other cloths: say which
    assert other_cloths.returncode == 2 and "cloths ['d']" in other_cloths.stderr and "['a', 'train']" in other_cloths.stderr


def test_verify_counterfactual_replays_recorded_attempts_under_another_rule(tmp_path):
    """scripts/verify_counterfactual.py: up to the first verify step where the rules disagree the
    attempt is the same; the other rule accepting there ends it with that step's mesh state, its
    rejecting a recorded accept leaves the outcome unknown."""
    import subprocess
    import sys

    good = {"fill": 0.95, "physical": 1.0, "overhang_px": [2, 3], "symmetry": 0.9}     # the raw rule accepts
    bad = {"fill": 0.95, "physical": 1.0, "overhang_px": [2, 3], "symmetry": 0.5}      # it rejects

    def att(seed, unfolded_before, action, checks, unfolded):
        return {"cloth": "b", "method": "own", "seed": seed, "unfolded": unfolded, "steps": [
            {"phase": "unfold", "action": "unfold", "after": {"unfolded": unfolded_before}},
            {"phase": "verify", "action": action, "checks": checks}]}

    recs = [att(1, True, "release", good, False),    # recorded rejected a true spread: accepts, unfolded
            att(2, True, "done", bad, True),          # recorded accepted what the raw rule rejects: unknown
            att(3, True, "done", good, True),         # both accept: same
            att(4, False, "release", good, False)]    # accepts a spread that was not unfolded
    f = tmp_path / "attempts.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in recs))
    r = subprocess.run([sys.executable, "scripts/verify_counterfactual.py", str(f)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    row = r.stdout.splitlines()[1].split()
    assert row[:4] == ["b", "4", "2", "2-3"] and " ".join(row[4:]) == "(1 / 1 / 1 / 1)"
    # a span-based rule needs the recorded span; without it the script says so instead of guessing
    r = subprocess.run([sys.executable, "scripts/verify_counterfactual.py", str(f), "--span-ref", "0.42"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "span_m" in r.stderr
    r = subprocess.run([sys.executable, "scripts/verify_counterfactual.py", str(tmp_path / "none.jsonl")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "none.jsonl" in r.stderr


class _StubStates:
    """Stands in for statenet.CornerStateModel: the same pattern on both sides."""

    def __init__(self, state):
        self.state = state

    def probabilities(self, depth, z_ee, rows, cols, prob, analysis):
        p = np.full(5, 0.01, np.float32)
        p[self.state] = 0.96
        return {"left": p, "right": p}


def test_learned_pattern_replaces_the_geometric_one_and_keeps_its_geometry(world, eval_cfg):
    w, cfg = world
    gamma = cfg["world"]["labels"]["gamma"]
    obs, edges, gt, _ = _frame(w, cfg, _diamond(w))        # two real corners
    # told both sides fold backward, the planner rotates (the geometric reading would grasp)
    d = FoldingPolicy(eval_cfg["policy"], gamma, _StubStates(BACKWARD)).act(obs, edges)
    assert d.name == "rotate" and "learned: folded_backward" in d.analysis["left"].reason
    assert d.analysis["left"].state == d.analysis["right"].state == BACKWARD
    # told real corner, it grasps the lateral point, at the corner's 3D position
    d = FoldingPolicy(eval_cfg["policy"], gamma, _StubStates(REAL_CORNER)).act(obs, edges)
    assert d.name == "grasp"
    err = np.linalg.norm(w.scene.verts[w.scene.corners[[1, 3]]] - d.action["target"], axis=1).min()
    assert err < cfg["world"]["robot"]["grasp_radius"], err


class _StubLocator:
    """Stands in for statenet.CornerLocatorModel: one peak per side."""

    def __init__(self, found):
        self.found = found

    def locations(self, depth, z_ee, rows, cols, prob, analysis):
        return self.found


def test_corner_locator_names_the_visible_corner_unless_unsure_or_excluded(world, eval_cfg):
    w, cfg = world
    gamma = cfg["world"]["labels"]["gamma"]
    obs, edges, gt, _ = _frame(w, cfg, _diamond(w))
    pcfg = dict(eval_cfg["policy"], locator={"states": ["forward_visible"], "min_presence": 0.5})
    probe = FoldingPolicy(pcfg, gamma, _StubStates(FORWARD_VISIBLE)).act(obs, edges)
    mask = probe.analysis["mask"]
    rr, cc = np.nonzero(mask)
    inner = (int(np.median(cc)), int(np.median(rr)))     # on the cloth, far from any corner
    off = (int(cc.max()) + 30, inner[1])                   # off the cloth, to the right
    low = (int(cc[rr == rr.max()].mean()), int(rr.max()))  # the lowest point: never grasped

    def act(found):
        pol = FoldingPolicy(pcfg, gamma, _StubStates(FORWARD_VISIBLE), _StubLocator(found))
        return pol.act(obs, edges)

    d = act({"left": (inner, 0.9), "right": (inner, 0.9)})
    assert d.name == "grasp" and "corner locator's peak (p 0.90)" in d.analysis[d.side].reason
    tol = pcfg["grasp"]["inward_px"] + 1                   # the grasp aims this far further in
    assert np.hypot(*np.subtract(d.pixels[0], inner)) <= tol, d.pixels
    # a peak off the cloth is moved onto its nearest silhouette pixel
    d = act({"left": (off, 0.9), "right": (off, 0.9)})
    k = int(np.argmin((cc - off[0]) ** 2 + (rr - off[1]) ** 2))
    assert d.name == "grasp" and np.hypot(d.pixels[0][0] - cc[k], d.pixels[0][1] - rr[k]) <= tol, d.pixels
    # unsure, or at an excluded corner: the hem is followed instead (as without a locator)
    ref = FoldingPolicy(pcfg, gamma, _StubStates(FORWARD_VISIBLE)).act(obs, edges)
    for found, why in (((inner, 0.2), "sees no free corner: p 0.20"), ((low, 0.9), "peak is at the lowest point")):
        d = act({"left": found, "right": found})
        assert why in d.analysis["left"].reason and why in d.analysis["right"].reason
        assert d.name == ref.name and d.pixels == ref.pixels
    # states it is not asked for keep the geometric target
    pol = FoldingPolicy(pcfg, gamma, _StubStates(REAL_CORNER), _StubLocator({"left": (inner, 0.9), "right": (inner, 0.9)}))
    assert "corner locator" not in pol.act(obs, edges).analysis["left"].reason


def test_learned_pattern_needs_its_model(eval_cfg):
    from unfolding.controller import state_model

    assert state_model({}, {"pattern": "geometric"}) is None
    with pytest.raises(ValueError, match="models.corner_state"):
        state_model({"corner_state": None}, {"pattern": "learned"})
    with pytest.raises(ValueError, match="geometric' or 'learned"):
        state_model({}, {"pattern": "magic"})
    from unfolding.controller import locator_model

    assert locator_model({}, {"pattern": "geometric", "locator": {"states": ["forward_visible"]}}) is None
    assert locator_model({}, {"pattern": "learned", "locator": {"states": []}}) is None
    with pytest.raises(ValueError, match="models.corner_locator"):
        locator_model({"corner_locator": None}, {"pattern": "learned", "locator": {"states": ["forward_visible"]}})
    with pytest.raises(ValueError, match="forward_hidden"):
        locator_model({}, {"pattern": "learned", "locator": {"states": ["forward_hidden"]}})
    # locator.override_p needs the locator even when it names no pattern's corner, and the learned pattern
    with pytest.raises(ValueError, match="models.corner_locator"):
        locator_model({"corner_locator": None}, {"pattern": "learned", "locator": {"states": [], "override_p": 0.95}})
    # the geometric pattern reads no learned state, so it ignores override_p as it ignores locator.states
    assert locator_model({}, {"pattern": "geometric", "locator": {"states": [], "override_p": 0.95}}) is None


def test_grasp_outcomes_follow_the_free_hand_through_a_regrasp(tmp_path):
    """scripts/grasp_outcomes.py: a grasp is scored by what the free hand holds after it, and a
    regrasp swaps which hand is free."""
    import subprocess
    import sys

    def grasp(true, pred, held, ok=True):
        return {"phase": "analyse", "action": "grasp", "side": "left", "true": {"left": true}, "pred": {"left": pred},
                "ok": ok, "after": {"unfolded": False, "coverage": 0.3, "held_corners": held}}

    steps = [grasp(0, 0, [2, 1]),                 # arm 1 free: holds corner 1
             grasp(0, 0, [2, -1]),                # off every corner
             grasp(0, 2, [2, 3]),                 # state read wrong: not counted
             {"phase": "regrasp", "action": "grasp", "ok": True, "after": {"held_corners": [2, -1]}},  # off corner
             {"phase": "regrasp", "action": "release", "after": {"held_corners": [-1, 1]}},
             grasp(2, 2, [0, 1]),                 # now arm 0 is free: holds corner 0
             grasp(2, 2, [-1, 1], ok=False),      # found no cloth
             {"phase": "regrasp", "action": "move", "note": "the silhouette reaches the frame's bottom: lift"},
             {"phase": "regrasp", "action": "grasp", "ok": True, "after": {"held_corners": [3, 1]}}]   # corner 3
    f = tmp_path / "attempts.jsonl"
    f.write_text(json.dumps({"cloth": "b", "method": "own", "seed": 1, "steps": steps}) + "\n")
    r = subprocess.run([sys.executable, "scripts/grasp_outcomes.py", str(f)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = {ln.split()[2]: ln.split()[3:7] for ln in r.stdout.splitlines()[1:]}
    assert rows["real_corner"] == ["2", "1", "1", "0"]
    assert rows["forward_visible"] == ["2", "1", "0", "1"]
    regrasps = {ln.split()[1]: ln.split()[4:8] for ln in r.stdout.splitlines()[1:] if "lowest" in ln}
    assert regrasps == {"regrasp": ["1", "0", "1", "0"], "regrasp_lifted": ["1", "1", "0", "0"]}


def _spread_obs(rows: int):
    """A synthetic spread towel: a rectangle of `rows` rows at 1 m below two gripper pixels."""
    from clothsim.camera import project

    T = look_at([0, -1.0, 1.0], [0, 0, 1.0])
    K = np.array([[365.5, 0, 256], [0, 365.5, 212], [0, 0, 1]], float)
    poses = np.zeros((2, 7), np.float32)
    poses[:, 3] = 1
    poses[0, :3], poses[1, :3] = [-0.15, 0, 1.1], [0.15, 0, 1.1]
    (u0, v0), (u1, v1) = project(poses[:, :3].astype(float), K, T)[0]
    depth = np.zeros((424, 512), np.float32)
    r0 = int(np.ceil(max(v0, v1))) + 4
    depth[r0:r0 + rows, int(u0):int(u1) + 1] = 1.0
    return {"depth": depth, "intrinsics": K.astype(np.float32), "extrinsics": T.astype(np.float32),
            "gripper_poses": poses, "grippers_closed": np.array([1, 1], np.int8)}


@pytest.mark.parametrize("max_pulls", [0, 1, 3])
def test_tension_pulls_outward_while_the_spread_cloth_still_grows(eval_cfg, max_pulls):
    """After Unfold the free hand pulls outward by tension.step while the silhouette's area
    below the hands grew by at least min_gain on the last pull, at most max_pulls times; then the
    same frame goes to the after-Unfold check."""
    pc = eval_cfg["policy"]
    pc["tension"].update(step=0.02, min_gain=0.01, max_pulls=max_pulls)
    pol = FoldingPolicy(pc, 0.35)
    pol.phase = "unfold"
    d = pol.act(_spread_obs(100), None)
    assert d.name == "unfold" and pol.phase == "tension"
    names = []
    for rows in (100, 110, 111, 130):        # grows 10 %, then 0.9 % (< min_gain): taut
        obs = _spread_obs(rows)
        d = pol.act(obs, None)
        names.append(d.phase)
        if d.phase != "tension":
            break
        target = d.action["path"][-1]
        np.testing.assert_allclose(target, obs["gripper_poses"][1][:3] + [0.02, 0, 0], atol=1e-6)  # outward
        assert d.action["arm"] == 1 and d.name == "move"
    assert names == {0: ["verify"], 1: ["tension", "verify"], 3: ["tension", "tension", "verify"]}[max_pulls]
    assert d.checks is not None and "fill" in d.checks      # the check ran on the frame that stopped it


def _quad_mask(pts, shape=(120, 160)):
    import cv2

    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.array(pts, np.int32)], 1)
    return m.astype(bool)


def test_symmetry_ignores_taper_and_tilt_but_sees_a_hand_off_its_corner():
    """policy.symmetry: a spread held by two adjacent corners is its own mirror image about the
    hands' bisector whether it hangs as a rectangle or tapers (a soft cloth stretched at the top),
    and at any tilt of the hands' line; a corner folded away under one hand breaks it, though the
    rectangle fill of that shape is higher than the taper's."""
    from unfolding.policy import rect_fill, symmetry

    gu, gv = np.array([40.0, 120.0]), np.array([20.0, 20.0])
    rect = _quad_mask([(40, 20), (120, 20), (120, 100), (40, 100)])
    taper = _quad_mask([(40, 20), (120, 20), (108, 100), (52, 100)])
    cut = _quad_mask([(40, 20), (120, 20), (120, 100), (64, 100), (40, 70)])
    assert symmetry(rect, gu, gv) > 0.97 and symmetry(taper, gu, gv) > 0.97
    assert symmetry(cut, gu, gv) < 0.9
    assert rect_fill(taper) < rect_fill(cut)          # what fill alone would get backwards
    # tilted hands: the same rectangle turned by 20 degrees about its top-left corner
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    R = lambda x, y: (40 + c * (x - 40) - s * (y - 20), 20 + s * (x - 40) + c * (y - 20))
    tilted = _quad_mask([R(40, 20), R(120, 20), R(120, 100), R(40, 100)], (160, 200))
    (u0, v0), (u1, v1) = R(40, 20), R(120, 20)
    assert symmetry(tilted, np.array([u0, u1]), np.array([v0, v1])) > 0.95
    assert symmetry(rect, np.array([80.0, 80.0]), gv) == 0.0       # one point: no bisector


def test_shape_rule_taper_branch_accepts_a_symmetric_taper_but_not_a_cut_corner():
    """policy.shape_ok: a soft cloth's taper fails min_fill; the taper branch (lower fill, stricter
    symmetry) accepts it, and still rejects a corner folded away under one hand at the same fill."""
    from unfolding.policy import rect_fill, shape_ok, symmetry

    gu, gv = np.array([40.0, 120.0]), np.array([20.0, 20.0])
    taper = _quad_mask([(40, 20), (120, 20), (108, 100), (52, 100)])
    cut = _quad_mask([(40, 20), (120, 20), (120, 100), (80, 100), (40, 50)])
    ft, st = rect_fill(taper), symmetry(taper, gu, gv)
    fc, sc = rect_fill(cut), symmetry(cut, gu, gv)
    assert ft < 0.92 and fc < 0.92 and st > 0.95 and sc < 0.9
    branch = {"min_fill": min(ft, fc) - 0.01, "min_symmetry": 0.93}
    assert not shape_ok(ft, st, 0.92, None, None)
    assert shape_ok(ft, st, 0.92, None, branch)
    assert not shape_ok(fc, sc, 0.92, None, branch)
    # the main rule's own symmetry floor (min_symmetry) rejects an asymmetric spread that fills its box
    assert shape_ok(0.95, sc, 0.92, None, branch) and not shape_ok(0.95, sc, 0.92, 0.9, branch)
    # a taper rule that lacks a threshold is a clear error, here and when the policy is built
    with pytest.raises(ValueError, match="policy.verify.taper.*min_symmetry"):
        shape_ok(0.95, sc, 0.92, None, {"min_fill": 0.85})


def test_policy_rejects_a_taper_rule_without_its_thresholds(eval_cfg):
    from unfolding.policy import FoldingPolicy

    pc = eval_cfg["policy"]
    pc["verify"]["taper"] = {"min_fill": 0.85}
    with pytest.raises(ValueError, match="policy.verify.taper"):
        FoldingPolicy(pc, eval_cfg["world"]["labels"]["gamma"])


def test_hands_line_passes_through_both_grippers_and_is_flat_when_they_share_a_column():
    """below_hands cuts the silhouette at this line; done_off_corner.py counts the cloth above it."""
    from unfolding.policy import hands_line

    line = hands_line(np.array([10.0, 30.0]), np.array([40.0, 50.0]), 64)
    assert line.shape == (64,)
    assert line[10] == pytest.approx(40.0) and line[30] == pytest.approx(50.0)
    assert line[20] == pytest.approx(45.0) and line[0] == pytest.approx(35.0)
    flat = hands_line(np.array([20.0, 20.5]), np.array([40.0, 52.0]), 8)
    assert np.allclose(flat, 52.0)


def test_verify_rejects_an_asymmetric_spread_only_when_min_symmetry_is_set(world, eval_cfg):
    """verify.min_symmetry (null = off) rejects on its own: same frame, same other checks."""
    w, cfg = world
    obs, edges, _, _ = _frame(w, cfg, _diamond(w))
    # the free hand level with the holder, 0.3 m across the view: a spread-like pair of hands
    obs["gripper_poses"][1, :3] = obs["gripper_poses"][HOLDER, :3] + np.array([0.3, 0.0, 0.0], np.float32)
    pc = eval_cfg["policy"]
    pc["verify"].update(min_fill=0.0, max_overhang_px=None, min_symmetry=None, taper=None, span_ref_m=None)
    pol = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"])
    from edgenet.pipeline import z_ee_from

    z_ee = z_ee_from(obs["extrinsics"], obs["gripper_poses"][0])
    ok, _, checks = pol.verify(obs, None, z_ee)
    assert ok and 0.0 <= checks["symmetry"] <= 1.0
    pc["verify"]["min_symmetry"] = min(checks["symmetry"] + 0.01, 1.0)
    ok2, why, _ = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"]).verify(obs, None, z_ee)
    assert not ok2 and "symmetry" in why
    # verify.span_ref_m: the same asymmetry between hands closer than span_ref_m is a smaller hand
    # offset in metres, so it passes the same threshold; between hands farther apart it fails worse
    span = checks["span_m"]
    assert span == pytest.approx(float(np.linalg.norm(np.diff(obs["gripper_poses"][:, :3], axis=0))), abs=1e-3)
    assert 0.05 < checks["symmetry"] < 0.97    # the diamond is partly its mirror image about the bisector
    pc["verify"]["span_ref_m"] = 2.0 * span
    ok3, why3, c3 = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"]).verify(obs, None, z_ee)
    assert ok3 and c3["span_symmetry"] > c3["symmetry"] and f"{2.0 * span}" in why3
    pc["verify"]["span_ref_m"] = 0.5 * span
    ok4, _, c4 = FoldingPolicy(pc, cfg["world"]["labels"]["gamma"]).verify(obs, None, z_ee)
    assert not ok4 and c4["span_symmetry"] < c4["symmetry"]


def test_span_symmetry_rescales_the_iou_deficit_to_a_reference_span(eval_cfg):
    """1 - IoU grows like 2 d / span for a hand d short of its corner: span_symmetry maps a
    measured IoU to the one the same offset gives between hands span_ref_m apart."""
    from unfolding.policy import FoldingPolicy, span_symmetry

    assert span_symmetry(0.8, 0.3, None) == 0.8                          # off: as measured
    assert span_symmetry(0.8, 0.42, 0.42) == pytest.approx(0.8)           # at the reference span
    assert span_symmetry(0.8, 0.3, 0.42) == pytest.approx(1 - 0.2 * 0.3 / 0.42)   # narrower: less deficit
    assert span_symmetry(0.8, 0.6, 0.42) == pytest.approx(1 - 0.2 * 0.6 / 0.42)   # wider: more
    assert span_symmetry(0.2, 2.0, 0.42) == 0.0                           # clipped to [0, 1]
    for bad in (0.0, -0.1, "0.42"):
        with pytest.raises(ValueError, match="policy.verify.span_ref_m"):
            span_symmetry(0.9, 0.3, bad)
    pc = eval_cfg["policy"]
    pc["verify"]["span_ref_m"] = 0.0
    with pytest.raises(ValueError, match="policy.verify.span_ref_m"):
        FoldingPolicy(pc, eval_cfg["world"]["labels"]["gamma"])


def test_visible_corner_depth_rule_takes_the_flap_in_front(eval_cfg):
    """grasp.depth_percentile_visible: a forward fold's corner lies on a flap in front of the
    sheet; where the flap fills less than a quarter of the depth window, the default percentile
    (25) reads the sheet behind, and 0 reads the flap. Real corners keep depth_percentile."""
    from unfolding.policy import FoldingPolicy

    pc = eval_cfg["policy"]
    w = int(pc["grasp"]["depth_window_px"])
    depth = np.zeros((60, 80), np.float32)
    depth[10:50, 10:70] = 0.86                      # the sheet
    r, c = 30, 40
    depth[r - w:r, c + 1:c + w + 1] = 0.62          # a flap's tip: the upper-right corner of the window
    mask = depth > 0
    assert (depth[r - w:r + w + 1, c - w:c + w + 1] == 0.62).mean() < pc["grasp"]["depth_percentile"] / 100
    obs = {"depth": depth, "intrinsics": np.array([[365.5, 0, 40], [0, 365.5, 30], [0, 0, 1]], np.float32),
           "extrinsics": np.eye(4, dtype=np.float32)}
    pol = FoldingPolicy(pc, eval_cfg["world"]["labels"]["gamma"])
    push = float(pc["grasp"]["push_in"])
    assert pol.to_world((c, r), obs, mask)[2] == pytest.approx(0.86 + push, abs=1e-3)
    assert pol.to_world((c, r), obs, mask, 0)[2] == pytest.approx(0.62 + push, abs=1e-3)


@pytest.mark.parametrize("state,expect", [(FORWARD_VISIBLE, 0.0), (REAL_CORNER, None)])
def test_visible_corner_grasp_uses_its_depth_rule(world, eval_cfg, monkeypatch, state, expect):
    w, cfg = world
    obs, edges, _, _ = _frame(w, cfg, _diamond(w))
    pcfg = dict(eval_cfg["policy"], grasp=dict(eval_cfg["policy"]["grasp"], depth_percentile_visible=0.0),
                locator={"states": ["forward_visible"], "min_presence": 0.5})
    gamma = cfg["world"]["labels"]["gamma"]
    rr, cc = np.nonzero(FoldingPolicy(pcfg, gamma, _StubStates(state)).act(obs, edges).analysis["mask"])
    inner = (int(np.median(cc)), int(np.median(rr)))     # a target on the cloth for the visible corner
    seen = []
    to_world = FoldingPolicy.to_world
    monkeypatch.setattr(FoldingPolicy, "to_world",
                        lambda self, px, o, m, percentile=None: seen.append(percentile) or to_world(self, px, o, m, percentile))
    d = FoldingPolicy(pcfg, gamma, _StubStates(state), _StubLocator({"left": (inner, 0.9), "right": (inner, 0.9)})).act(obs, edges)
    assert d.name == "grasp" and seen == [expect], (d.name, seen)


def test_attempt_seeds_are_a_range_or_an_explicit_list():
    """episodes.seeds reruns chosen attempts (the simulation is deterministic per seed); without it
    the seeds are first_seed .. first_seed + attempts - 1. A bad list is refused by name."""
    from unfolding.protocol import attempt_seeds

    assert attempt_seeds({"episodes": {"first_seed": 200000, "attempts": 3, "seeds": None}}) == [200000, 200001, 200002]
    assert attempt_seeds({"episodes": {"first_seed": 7, "attempts": 2}}) == [7, 8]
    assert attempt_seeds({"episodes": {"first_seed": 0, "attempts": 20, "seeds": [200015, 200009]}}) == [200015, 200009]
    for bad in ([], [3, 3], [1.5], [-1], "200009", 200009, [True]):
        with pytest.raises(ValueError, match="episodes.seeds"):
            attempt_seeds({"episodes": {"first_seed": 0, "attempts": 1, "seeds": bad}})


@pytest.mark.slow
def test_regrasp_probe_scores_the_lift_on_a_cut_off_towel():
    """scripts/regrasp_probe.py on cloth c's first attempt seed, whose silhouette reaches the frame's
    bottom (the diagonal corner hangs out of view): the lifted regrasp holds a corner, and without the
    lift the grasp at the frame's edge takes the hem above it (docs/regrasp_probe.txt)."""
    import subprocess
    import sys

    base = [sys.executable, "scripts/regrasp_probe.py", "c", "200000", "1", "policy.pattern=geometric",
            "policy.locator.states=[]"]
    lifted = subprocess.run(base, capture_output=True, text=True)
    assert lifted.returncode == 0, lifted.stderr
    assert "mask_bottom 0 " in lifted.stdout and "c: 1/1 regrasps hold a corner" in lifted.stdout, lifted.stdout
    flat = subprocess.run(base + ["policy.regrasp.lift_m=0"], capture_output=True, text=True)
    assert flat.returncode == 0, flat.stderr
    assert "MISS" in flat.stdout and "c: 0/1 regrasps hold a corner" in flat.stdout, flat.stdout
    usage = subprocess.run(base[:3], capture_output=True, text=True)
    assert usage.returncode == 2 and "regrasp_probe.py c 200000 4" in usage.stderr


@pytest.mark.parametrize("then", ["spread", "look"])
def test_after_a_follow_edge_the_policy_spreads_or_releases_to_look_again(world, eval_cfg, then):
    """policy.follow.then: spread goes on to the Unfold with what the slide holds; look (seed
    003's "reveal the corner, then grasp it") releases, leaves the view and analyses a new frame,
    once per run of hidden readings: a second slide in a row spreads."""
    from clothsim.states import FORWARD_HIDDEN

    class Hidden:
        def probabilities(self, depth, z, rows, cols, prob, a):
            p = np.array([0, 0, 0, 1, 0], np.float32)
            return {"left": p, "right": p}

    w, cfg = world
    pos, _ = _fold(_diamond(w), w.scene, 1, 0.12, 0.02)
    obs, edges, _, _ = _frame(w, cfg, pos)
    gamma = cfg["world"]["labels"]["gamma"]
    pc = dict(eval_cfg["policy"], pattern="learned", locator=dict(eval_cfg["policy"]["locator"], states=[]),
              follow=dict(eval_cfg["policy"]["follow"], then=then))
    pol = FoldingPolicy(pc, gamma, state_model=Hidden())
    d = pol.act(obs, edges)
    assert d.name == "follow_edge" and pol.phase == "follow_check", d.note
    assert d.analysis[d.side].state == FORWARD_HIDDEN
    held = dict(obs, grippers_closed=np.array([1, 1], np.int8))
    d = pol.act(held, edges)
    if then == "spread":
        assert (d.name, d.phase) == ("move", "spread")
        return
    assert (d.name, d.phase) == ("release", "follow") and pol.looked
    assert (pol.act(obs, edges).name, pol.phase) == ("move", "analyse")     # the free hand leaves the view
    d = pol.act(obs, edges)                   # a new frame: hidden again, a second slide
    assert d.name == "follow_edge" and pol.phase == "follow_check"
    assert (pol.act(held, edges).name, pol.phase) == ("move", "unfold")     # ... which spreads
    with pytest.raises(ValueError, match="policy.follow.then must be spread or look"):
        FoldingPolicy(dict(pc, follow=dict(pc["follow"], then="peek")), gamma)


def test_a_hidden_reading_along_the_outline_beside_a_backward_one_rotates_or_regrasps_instead(world, eval_cfg,
                                                                                             monkeypatch):
    """policy.follow.outline_share: a Follow-Edge whose followed edge has at least that share of
    its points on the outline, with the other lateral point read folded backward, gives way to
    outline_instead: Rotates while max_rotations allows, or one regrasp of the lowest point per
    attempt. null never; a share above the path's never either."""
    from unfolding.policy import outline_share

    hidden, backward = np.array([0, 0, 0, 1, 0], np.float32), np.array([0, 1, 0, 0, 0], np.float32)

    class States:
        def __init__(self, side=None):
            self.side = side

        def probabilities(self, depth, z, rows, cols, prob, a):
            return {s: hidden if self.side in (None, s) else backward for s in ("left", "right")}

    w, cfg = world
    pos, _ = _fold(_diamond(w), w.scene, 1, 0.12, 0.02)
    obs, edges, _, _ = _frame(w, cfg, pos)
    gamma = cfg["world"]["labels"]["gamma"]
    base = dict(eval_cfg["policy"], pattern="learned", locator=dict(eval_cfg["policy"]["locator"], states=[]))
    assert (base["follow"]["outline_share"], base["follow"]["outline_instead"]) == (0.5, "regrasp")
    base = dict(base, follow=dict(base["follow"], outline_share=None))
    rule = lambda v, then="rotate": dict(base, follow=dict(base["follow"], outline_share=v, outline_instead=then))
    d = FoldingPolicy(base, gamma, state_model=States()).act(obs, edges)
    assert d.name == "follow_edge", d.note
    side = d.side
    other = "right" if side == "left" else "left"
    share = outline_share(d.analysis[side].path, d.analysis["geometry"]["contour_mask"])
    assert f"{share:.2f} of the followed edge on the outline" in d.note
    d = FoldingPolicy(base, gamma, state_model=States(side)).act(obs, edges)
    assert (d.name, d.side) == ("follow_edge", side), d.note          # null: the paper's order
    pol = FoldingPolicy(rule(0.0), gamma, state_model=States(side))
    for _ in range(int(base["max_rotations"])):
        d = pol.act(obs, edges)
        assert (d.name, d.side) == ("rotate", other) and "rotate instead" in d.note, d.note
    assert pol.act(obs, edges).name == "follow_edge"                   # no Rotates left: slide
    pol = FoldingPolicy(rule(0.0, "regrasp"), gamma, state_model=States(side))
    d = pol.act(obs, edges)
    assert (d.name, d.phase) in {("grasp", "regrasp"), ("move", "regrasp")} and "regrasp instead" in d.note, d.note
    pol.phase = "analyse"
    assert pol.act(obs, edges).name == "follow_edge"                   # once per attempt
    # a share above the path's: this path lies all on the outline (share 1), so the path's share
    # is set to 0.4 for the threshold's two sides
    import unfolding.policy as policy_module

    monkeypatch.setattr(policy_module, "outline_share", lambda path, mask: 0.4)
    d = FoldingPolicy(rule(0.41), gamma, state_model=States(side)).act(obs, edges)
    assert d.name == "follow_edge", d.note
    d = FoldingPolicy(rule(0.4), gamma, state_model=States(side)).act(obs, edges)
    assert d.name == "rotate", d.note
    monkeypatch.undo()
    d = FoldingPolicy(rule(0.0), gamma, state_model=States()).act(obs, edges)
    assert d.name == "follow_edge"                                     # the other side is not backward
    for bad in (1.5, -0.1, "all"):
        with pytest.raises(ValueError, match="policy.follow.outline_share must be null or a share"):
            FoldingPolicy(rule(bad), gamma)
    with pytest.raises(ValueError, match="policy.follow.outline_instead must be rotate or regrasp"):
        FoldingPolicy(rule(0.5, "shake"), gamma)


def test_a_point_off_the_cloth_takes_the_nearest_cloth_pixel_in_the_depth_band(eval_cfg):
    """to_world off the silhouette (a Follow-Edge's extension past the hem's end): the depth of
    the nearest cloth pixel within Z_EE +- gamma, never of one the silhouette's closing filled in
    (background depth, metres behind the towel)."""
    pc = eval_cfg["policy"]
    depth = np.zeros((60, 80), np.float32)
    depth[10:50, 10:70] = 0.86
    depth[10, 40] = 4.2                     # a filled-in hole on the cloth's top row
    mask = depth > 0
    poses = np.zeros((2, 7), np.float32)
    poses[:, 3] = 1
    poses[0, :3] = [0.0, -0.05, 0.86]       # the presenting hand: Z_EE = 0.86 m
    obs = {"depth": depth, "intrinsics": np.array([[365.5, 0, 40], [0, 365.5, 30], [0, 0, 1]], np.float32),
           "extrinsics": np.eye(4, dtype=np.float32), "gripper_poses": poses}
    pol = FoldingPolicy(pc, eval_cfg["world"]["labels"]["gamma"])
    push = float(pc["grasp"]["push_in"])
    row = 10 - int(pc["grasp"]["depth_window_px"]) - 3     # above the cloth: an empty window
    assert row > 0
    p = pol.to_world((40, row), obs, mask)
    assert p[2] == pytest.approx(0.86 + push, abs=2e-3)
    # on the cloth the window rule is unchanged
    assert pol.to_world((40, 30), obs, mask)[2] == pytest.approx(0.86 + push, abs=1e-3)


@pytest.mark.slow
def test_follow_edge_probe_finds_the_hidden_corner_behind_the_front_layer(tmp_path):
    """scripts/follow_edge_probe.py on a training-towel reset whose left lateral point is a forward
    fold with the corner hidden (docs/follow_edge_probe_train.txt): the slide is planned, the
    corner lies well behind the visible surface, and the row lands in --out and the --png sheet."""
    import subprocess
    import sys

    out, png = tmp_path / "probe.jsonl", tmp_path / "probe.png"
    r = subprocess.run([sys.executable, "scripts/follow_edge_probe.py", "--cases", "300046:left", "--out", str(out),
                        "--png", str(png), "models=release"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    row = json.loads(out.read_text().splitlines()[0])
    assert row["true"] == "forward_hidden" and row["planned"] and row["pinches"] > 0
    assert row["behind_m"] > 0.1 and not row["adjacent"] and row["natural"], row
    assert "1 of 1 slides planned" in r.stdout and png.stat().st_size > 0
    bad = subprocess.run([sys.executable, "scripts/follow_edge_probe.py", "--cases", "300046:top"],
                         capture_output=True, text=True)
    assert bad.returncode != 0 and "side must be left or right" in bad.stderr


def test_attempt_csv_table_merges_records_and_reruns(tmp_path):
    """scripts/attempt_csv_table.py: a rerun's row replaces the record's for its seed, and the
    table counts the merged rows; a file that is not an attempts CSV is named in the error."""
    import subprocess
    import sys

    head = "cloth,method,seed,unfolded,coverage,held_corners,correct_all_steps,classified_steps,correct_steps,actions,declared_done,error,action_sequence\n"
    rec, rerun = tmp_path / "rec.csv", tmp_path / "rerun.csv"
    rec.write_text(head + "b,own,1,0,0.8,0 -1,0,2,1,10,1,,x\nb,own,2,1,1.0,0 1,1,1,1,5,1,,y\n")
    rerun.write_text(head + "b,own,1,1,0.99,0 1,1,1,1,6,1,,z\n")
    out = tmp_path / "merged.csv"
    r = subprocess.run([sys.executable, "scripts/attempt_csv_table.py", str(rec), str(rerun), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "  2/2" in r.stdout and "100.0 % (2/2)" in r.stdout and "2/2 | 5.5 | -" in r.stdout, r.stdout
    assert out.read_text().count("\n") == 3 and ",z\n" in out.read_text()
    r = subprocess.run([sys.executable, "scripts/attempt_csv_table.py", str(rec), "--seeds", "1"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "  0/1" in r.stdout and "| 10.0 | 1" in r.stdout, r.stdout
    r = subprocess.run([sys.executable, "scripts/attempt_csv_table.py", str(rec), "--seeds", "5-9"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "no attempts left (--seeds 5-9)" in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "scripts/attempt_csv_table.py", str(rec), "--seeds", "1-x"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--seeds '1-x': expected ranges" in r.stderr, r.stderr
    bad = tmp_path / "bad.csv"
    bad.write_text("seed,unfolded\n1,1\n")
    r = subprocess.run([sys.executable, "scripts/attempt_csv_table.py", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and "bad.csv: not an attempts CSV" in r.stderr


def test_compare_attempts_pairs_seeds_and_counts_discordant_ones(tmp_path):
    """scripts/compare_attempts.py: only the seeds in both runs count; the unfolding seeds that
    differ, the per-step rates and their difference are the hand-counted ones; a run compared with
    itself differs by exactly zero; the exact sign test is McNemar's."""
    import subprocess
    import sys

    head = "cloth,method,seed,unfolded,coverage,held_corners,correct_all_steps,classified_steps,correct_steps,actions,declared_done,error,action_sequence\n"
    base, new = tmp_path / "base.csv", tmp_path / "new.csv"
    base.write_text(head + "".join(f"b,own,{s},{u},1.0,0 1,0,{n},{k},5,1,,x\n"
                                   for s, u, n, k in [(1, 1, 2, 1), (2, 0, 2, 0), (3, 1, 1, 1), (4, 1, 1, 1)]))
    new.write_text(head + "".join(f"b,own,{s},{u},1.0,0 1,0,{n},{k},5,1,,x\n"
                                  for s, u, n, k in [(1, 1, 2, 2), (2, 1, 2, 1), (3, 1, 1, 1), (4, 0, 1, 0), (5, 0, 9, 0)]))
    run = lambda *a: subprocess.run([sys.executable, "scripts/compare_attempts.py", *map(str, a)],
                                    capture_output=True, text=True)
    r = run(base, new, "--bootstrap", 300)
    assert r.returncode == 0, r.stderr
    row = r.stdout.splitlines()[1]
    assert "|     4 |    3 / 3 " in row and "| 1 / 1 (p 1.00) |" in row, row
    assert "50.0 % (3/6) /  66.7 % (4/6) | +16.7 [" in row, row
    lo, hi = (float(x) for x in row.split("[")[1].split("]")[0].split(","))
    assert -100 <= lo <= 16.7 <= hi <= 100 and lo < hi
    assert "|  5.00 /  5.00                | +0.00 [+0.00, +0.00]" in row, row      # 5 actions each
    same = run(base, base, "--bootstrap", 50)
    assert same.returncode == 0 and "+0.0 [ +0.0,  +0.0]" in same.stdout, same.stdout
    other = tmp_path / "other.csv"
    other.write_text(head + "a,own,1,1,1.0,0 1,1,1,1,5,1,,x\n")
    r = run(base, other)
    assert r.returncode == 2 and "share no (cloth, method, seed)" in r.stderr, r.stderr
    r = run(base, new, "--seeds", "2-3", "--bootstrap", 0)
    assert r.returncode == 0 and "|     2 |    1 / 2 " in r.stdout and "| 0 / 1 (p 1.00) |" in r.stdout, r.stdout
    r = run(base, new, "--seeds", "7-9")
    assert r.returncode == 2 and "among --seeds 7-9" in r.stderr, r.stderr
    # two cloths of own and one of oracle: one pooled row for own, none mixing in the oracle
    two, two_new = tmp_path / "two.csv", tmp_path / "two_new.csv"
    rows = [("a", "own", 1, 1, 1, 1), ("b", "own", 1, 1, 2, 1), ("b", "oracle", 1, 0, 2, 2)]
    two.write_text(head + "".join(f"{c},{m},{s},{u},1.0,0 1,0,{n},{k},5,1,,x\n" for c, m, s, u, n, k in rows))
    two_new.write_text(head + "".join(f"{c},{m},{s},1,1.0,0 1,0,{n},{n},5,1,,x\n" for c, m, s, u, n, k in rows))
    r = run(two, two_new, "--bootstrap", 0)
    assert r.returncode == 0, r.stderr
    pooled = [ln for ln in r.stdout.splitlines() if ln.startswith("pooled")]
    assert len(pooled) == 1 and pooled[0].startswith("pooled own") and "|     2 |    2 / 2 " in pooled[0], r.stdout
    assert "66.7 % (2/3) / 100.0 % (3/3)" in pooled[0], pooled[0]
    # actions per attempt: paired means, hand-counted (base 5, 7 / new 4, 4 over the two own seeds)
    two.write_text(head + "a,own,1,1,1.0,0 1,0,1,1,5,1,,x\nb,own,1,1,1.0,0 1,0,1,1,7,1,,x\n")
    two_new.write_text(head + "a,own,1,1,1.0,0 1,0,1,1,4,1,,x\nb,own,1,1,1.0,0 1,0,1,1,4,1,,x\n")
    r = run(two, two_new, "--bootstrap", 20)
    pooled = [ln for ln in r.stdout.splitlines() if ln.startswith("pooled")]
    assert r.returncode == 0 and "|  6.00 /  4.00                | -2.00 [-2.00, -2.00]" in pooled[0], r.stdout
    sys.path.insert(0, "scripts")
    try:
        from compare_attempts import sign_test
    finally:
        sys.path.remove("scripts")
    assert sign_test(0, 5) == pytest.approx(2 / 32) and sign_test(3, 3) == 1.0 and sign_test(0, 0) == 1.0


def test_compare_attempts_judges_changed_attempts(tmp_path):
    """compare_attempts.py's changed-attempt lines: only seeds whose action sequence differs count;
    failed -> unfolded and fewer actions are better, the reverse worse, equal outcome and count or
    both failed a tie; the one-sided sign test is the binomial tail, hand-computed; a method seen on
    two cloths gets a pooled line."""
    import subprocess
    import sys
    from math import comb

    head = "cloth,method,seed,unfolded,coverage,held_corners,correct_all_steps,classified_steps,correct_steps,actions,declared_done,error,action_sequence\n"
    row = lambda s, u, n, seq: f"b,own,{s},{u},1.0,0 1,0,1,1,{n},1,,{seq}\n"
    base, new = tmp_path / "base.csv", tmp_path / "new.csv"
    row_d = lambda s, u, n, seq: row(s, u, n, seq).replace("b,", "d,", 1)
    base.write_text(head + row(1, 0, 30, "x") + row(2, 1, 9, "x") + row(3, 1, 5, "x") + row(4, 1, 7, "x y")
                    + row(5, 0, 30, "x") + row(6, 1, 4, "same") + row_d(1, 1, 8, "x") + row_d(2, 1, 3, "x"))
    new.write_text(head + row(1, 1, 12, "y") + row(2, 1, 6, "y") + row(3, 0, 30, "y") + row(4, 1, 7, "y x")
                   + row(5, 0, 30, "y") + row(6, 1, 4, "same") + row_d(1, 1, 5, "y") + row_d(2, 1, 3, "x"))
    r = subprocess.run([sys.executable, "scripts/compare_attempts.py", str(base), str(new), "--bootstrap", "0"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "b own: 5 of 6 attempts changed: better 2, worse 1, ties 2; one-sided sign test p 0.500" in r.stdout, r.stdout
    assert "better: 1 (failed->12), 2 (9->6)" in r.stdout and "worse : 3 (5->failed)" in r.stdout, r.stdout
    assert "tie   : 4 (7->7), 5 (failed->failed)" in r.stdout and "6 (" not in r.stdout.split("tie   : 4")[-1].split("\n")[0], r.stdout
    # a second cloth: its own line, then the method's pooled counts over both (b's 2/1/2 with d's 1/0/0)
    assert "d own: 1 of 2 attempts changed: better 1, worse 0, ties 0; one-sided sign test p 0.500" in r.stdout, r.stdout
    assert "own, pooled over b, d: 6 of 8 attempts changed: better 3, worse 1, ties 2; one-sided sign test p 0.312" in r.stdout, r.stdout
    sys.path.insert(0, "scripts")
    try:
        from compare_attempts import sign_test_greater
    finally:
        sys.path.remove("scripts")
    assert sign_test_greater(10, 5) == pytest.approx(sum(comb(15, i) for i in range(10, 16)) / 2 ** 15)
    assert sign_test_greater(5, 0) == pytest.approx(1 / 32) and sign_test_greater(0, 0) == 1.0


def test_look_again_turns_counts_what_follows_each_rotate():
    """scripts/look_again_turns.py: a Rotate whose note carries the policy's look-again marker counts
    apart from the other Rotates; the Waits after it are counted and the next judged step scores it;
    a Rotate at an attempt's end has no next reading. Hand-counted."""
    import sys

    sys.path.insert(0, "scripts")
    try:
        from look_again_turns import LOOK_AGAIN, after_rotates
    finally:
        sys.path.remove("scripts")
    step = lambda action, correct=None, note="": {"action": action, "correct": correct, "note": note}
    look = f"learned: forward_visible (p 0.61); p 0.61 {LOOK_AGAIN}: rotate and look again"
    recs = [{"cloth": "c", "steps": [step("rotate", False, look), step("wait"), step("wait"), step("grasp", True),
                                     step("rotate", True, "folded backward"), step("grasp", False)]},
            {"cloth": "c", "steps": [step("rotate", True, look), step("unfold"), step("grasp", False),
                                     step("rotate", True, look), step("wait")]}]
    got = after_rotates(recs)
    # look again: 3 Rotates, 2 + 1 Waits, next readings: right (after the Waits), none (an unjudged
    # unfold stops the search), none (the attempt ends)
    assert got == {("c", "look again"): [3, 3, 1, 1], ("c", "other"): [1, 0, 1, 0]}
    assert "< look_again.min_p" in LOOK_AGAIN


def test_state_confidence_coverage_counts_kept_points():
    """scripts/state_confidence.py's coverage: the share kept and the accuracy of the kept points at
    each threshold, hand-counted; mismatched shapes are named."""
    sys_path = "scripts"
    import sys

    sys.path.insert(0, sys_path)
    try:
        from state_confidence import coverage
    finally:
        sys.path.remove(sys_path)
    prob = np.array([[0.9, 0.1], [0.6, 0.4], [0.3, 0.7], [0.55, 0.45]])
    true = np.array([0, 1, 1, 0])           # right, wrong, right, right
    rows = coverage(prob, true, (0.0, 0.6, 0.8, 0.99))
    assert rows[0] == (0.0, 1.0, 0.75)
    assert rows[1] == (0.6, 0.75, pytest.approx(2 / 3))
    assert rows[2] == (0.8, 0.25, 1.0) and rows[3] == (0.99, 0.0, None)
    with pytest.raises(ValueError, match="must be"):
        coverage(prob, true[:3])


def test_rule_margins_bins_points_by_their_distance_to_the_state_rule(tmp_path):
    """scripts/rule_margins.py: each judged point's margin is its nearest distance to corner_tol
    (via diag_m or g) or to max_fold of the diagonal; unjudged points and steps without ref are
    left out; the acted-on point is told apart."""
    import subprocess
    import sys

    def step(side, true, pred, ref, judged=("left", "right")):
        return {"phase": "analyse", "action": "grasp", "side": side, "true": true, "pred": pred,
                "judged": list(judged), "ref": ref}

    # cloth a: 0.54 x 0.36 m, diagonal 0.649 m, max_fold 0.6 -> 0.389 m; corner_tol 0.04 m
    steps = [step("left", {"left": 0, "right": 2}, {"left": 0, "right": 4},
                  {"left": {"corner": 0, "g": 0.0, "diag_m": 0.36},       # |0 - 0.04| = 4 cm: 2-5 cm
                   "right": {"corner": 1, "g": 0.30, "diag_m": 0.05}}),   # |0.05 - 0.04| = 1 cm: 0-2 cm
             step("right", {"left": 1, "right": 2}, {"left": 1, "right": 2},
                  {"left": {"corner": 3, "g": 0.37, "diag_m": 0.30},      # |0.389 - 0.37| = 1.9 cm: 0-2 cm
                   "right": {"corner": 1, "g": 0.20, "diag_m": 0.20}}),   # 16 cm: >= 10 cm
             step("left", {"left": 4, "right": 3}, {"left": 4, "right": 1},
                  {"left": {"corner": -1, "g": None, "diag_m": 0.01},
                   "right": {"corner": 1, "g": 0.12, "diag_m": None}}, judged=("right",)),   # 8 cm: 5-10 cm
             {"phase": "analyse", "action": "shake", "side": None, "true": {"left": 2}, "pred": {"left": 1},
              "judged": ["left"]}]                                        # no ref: left out
    f = tmp_path / "attempts.jsonl"
    f.write_text(json.dumps({"cloth": "a", "method": "own", "seed": 1, "steps": steps}) + "\n")
    r = subprocess.run([sys.executable, "scripts/rule_margins.py", str(f)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "1 attempts, 5 judged lateral points" in r.stdout
    rows = {ln.split(" | ")[0]: ln.split(" | ")[1:] for ln in r.stdout.split("## all cloths")[1].splitlines()[2:]}
    assert rows["0-2 cm"][:4] == ["2", "1/2 (50.0 %)", "-", "1/2"]
    assert rows["0-2 cm"][4] == "forward_visible -> unknown 1"
    assert rows["2-5 cm"][:4] == ["1", "1/1 (100.0 %)", "1/1", "-"]
    assert rows["5-10 cm"][:4] == ["1", "0/1 (0.0 %)", "-", "0/1"]
    assert rows[">= 10 cm"][:4] == ["1", "1/1 (100.0 %)", "1/1", "-"]
    bad = subprocess.run([sys.executable, "scripts/rule_margins.py", str(tmp_path / "none.jsonl")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "none.jsonl: no such attempts file" in bad.stderr


def test_step_readings_counts_learned_against_geometric(tmp_path):
    """scripts/step_readings.py: per true state, the learned and the geometric readings' hits and
    where only one is right, hand-counted; the learned reading binned by its probability; steps
    without probabilities are left out."""
    import subprocess
    import sys

    def probs(k, p):
        v = [round((1 - p) / 4, 4)] * 5
        v[k] = p
        return v

    steps = [{"phase": "analyse", "action": "grasp", "side": "left", "judged": ["left", "right"],
              "true": {"left": 0, "right": 2}, "pred": {"left": 0, "right": 3}, "geometric": {"left": 1, "right": 2},
              "probs": {"left": probs(0, 0.95), "right": probs(3, 0.6)}},
             {"phase": "analyse", "action": "grasp", "side": "right", "judged": ["left"],
              "true": {"left": 1, "right": 4}, "pred": {"left": 1, "right": 4}, "geometric": {"left": 1, "right": 4},
              "probs": {"left": probs(1, 0.75), "right": probs(4, 0.99)}},
             {"phase": "analyse", "action": "shake", "side": "left", "judged": ["left"],
              "true": {"left": 2}, "pred": {"left": 1}}]                         # no probs: left out
    f = tmp_path / "attempts.jsonl"
    f.write_text(json.dumps({"cloth": "train", "method": "own", "seed": 1, "steps": steps}) + "\n")
    r = subprocess.run([sys.executable, "scripts/step_readings.py", str(f)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = {ln.split(" | ")[0]: ln.split(" | ")[1:] for ln in r.stdout.splitlines() if " | " in ln}
    assert rows["real_corner"] == ["1", "1 (100.0 %)", "0 (0.0 %)", "1", "0", "0"]
    assert rows["folded_backward"] == ["1", "1 (100.0 %)", "1 (100.0 %)", "0", "0", "0"]
    assert rows["forward_visible"] == ["1", "0 (0.0 %)", "1 (100.0 %)", "0", "1", "0"]
    assert rows["all"] == ["3", "2 (66.7 %)", "2 (66.7 %)", "1", "1", "0"]
    assert "forward_hidden" not in rows and "< 0.5" not in rows
    assert rows["0.5-0.7"] == ["1", "0 (0.0 %)", "1 (100.0 %)", "0, 0"]
    assert rows["0.7-0.8"] == ["1", "1 (100.0 %)", "1 (100.0 %)", "0, 0"]
    assert rows[">= 0.9"] == ["1", "1 (100.0 %)", "0 (0.0 %)", "1, 1"]
    none = tmp_path / "old.jsonl"
    none.write_text(json.dumps({"cloth": "a", "method": "own", "seed": 2, "steps": steps[2:]}) + "\n")
    r = subprocess.run([sys.executable, "scripts/step_readings.py", str(none)], capture_output=True, text=True)
    assert r.returncode == 1 and "no analysed step with `probs`" in r.stderr


def test_locator_override_grasps_a_sure_free_corner_instead_of_rotating(world, eval_cfg):
    """policy.locator.override_p: a point read folded backward or forward hidden whose corner
    locator is sure of a free corner in its window is grasped at the locator's peak instead of
    the Rotate or Follow-Edge; the reading itself is kept (the step records score it). Below
    override_p, off (null), when a real corner is read at the other point, or after max_misses
    grasps that found no cloth, the selector acts as before; the side whose grasp just failed to
    unfold goes second."""
    obs, edges, gamma, base = _learned_diamond(world, eval_cfg)
    # on by default, for hidden and unknown readings (docs/locator_override_hidden_b_s100350_549.txt)
    assert base["locator"]["override_p"] == 0.95 and base["locator"]["override_states"] == ["forward_hidden", "unknown"]
    base = dict(base, locator=dict(base["locator"], override_p=None, override_states=["folded_backward", "forward_hidden", "unknown"]))
    rr, cc = np.nonzero(FoldingPolicy(base, gamma, _StubStates(BACKWARD)).act(obs, edges).analysis["mask"])
    inner = (int(np.median(cc)), int(np.median(rr)))                   # on the cloth, off the excluded corners
    loc = lambda pl, pr: _StubLocator({"left": (inner, pl), "right": (inner, pr)})
    on = dict(base, locator=dict(base["locator"], override_p=0.9))
    assert FoldingPolicy(base, gamma, _StubStates(BACKWARD), loc(0.95, 0.95)).act(obs, edges).name == "rotate"
    for state, default in ((BACKWARD, "rotate"), (FORWARD_HIDDEN, "follow_edge")):
        pol = FoldingPolicy(on, gamma, _StubStates(state), loc(0.5, 0.95))
        d = pol.act(obs, edges)
        assert (d.name, d.side) == ("grasp", "right") and "locator.override_p" in d.note, d.note
        assert d.pixels == [pol.inward(inner, d.analysis["mask"], int(on["grasp"]["inward_px"]))]
        assert d.analysis["right"].state == state and pol.phase == "grasp_check"
        assert (d.analysis["left"].present, d.analysis["right"].present) == (0.5, 0.95)   # for the records
        d = FoldingPolicy(on, gamma, _StubStates(state), loc(0.85, 0.8)).act(obs, edges)
        assert d.name == default, d.note                              # below override_p
    # the side whose grasp just failed to unfold goes second, however sure
    pol = FoldingPolicy(on, gamma, _StubStates(BACKWARD), loc(0.96, 0.99))
    assert pol.act(obs, edges).side == "right"
    pol = FoldingPolicy(on, gamma, _StubStates(BACKWARD), loc(0.96, 0.99))
    pol.avoid_side = "right"
    assert pol.act(obs, edges).side == "left"
    # after max_misses grasps that found no cloth, the Shake comes first, as without the override
    pol = FoldingPolicy(on, gamma, _StubStates(BACKWARD), loc(0.99, 0.99))
    pol.misses = int(on["grasp"]["max_misses"])
    d = pol.act(obs, edges)
    assert d.name == "shake" and "found no cloth" in d.note and pol.misses == 0, d.note
    # a real corner read at the other point: the selector's own grasp goes first
    sides = _SideStates([0.96, 0.01, 0.01, 0.01, 0.01], [0.01, 0.96, 0.01, 0.01, 0.01])
    d = FoldingPolicy(on, gamma, sides, loc(0.5, 0.99)).act(obs, edges)
    assert (d.name, d.side) == ("grasp", "left") and "override_p" not in d.note, d.note
    for bad in (0.0, 1.5, "sure"):
        with pytest.raises(ValueError, match="policy.locator.override_p must be null or a probability"):
            FoldingPolicy(dict(base, locator=dict(base["locator"], override_p=bad)), gamma)
    # locator.override_states: only the readings listed are overruled
    only_hidden = dict(on, locator=dict(on["locator"], override_states=["forward_hidden", "unknown"]))
    d = FoldingPolicy(only_hidden, gamma, _StubStates(BACKWARD), loc(0.99, 0.99)).act(obs, edges)
    assert d.name == "rotate", d.note
    d = FoldingPolicy(only_hidden, gamma, _StubStates(FORWARD_HIDDEN), loc(0.5, 0.99)).act(obs, edges)
    assert (d.name, d.side) == ("grasp", "right") and "locator.override_p" in d.note, d.note
    for bad in (["real_corner"], "forward_hidden", ["hidden"]):
        with pytest.raises(ValueError, match="policy.locator.override_states must be a list of"):
            FoldingPolicy(dict(base, locator=dict(base["locator"], override_states=bad)), gamma)


def test_locator_override_table_counts_aims_and_hits_by_reading_and_band(tmp_path):
    """scripts/locator_override.py's table: per reading and P(present) floor, the points, the
    locator's aims and their hits, hand-counted, with the aimed points' true states; "not a grasp"
    pools backward, hidden and unknown readings. A folder without a manifest is refused by name."""
    import subprocess
    import sys

    sys.path.insert(0, "scripts")
    try:
        from locator_override import table
    finally:
        sys.path.remove("scripts")
    d = {"true": np.array([0, 1, 3, 3, 1, 2]), "read": np.array([0, 1, 1, 3, 4, 2]),
         "present": np.array([0.99, 0.95, 0.85, 0.97, 0.99, 0.4]),
         "aimed": np.array([1, 1, 1, 1, 0, 0], bool), "hit": np.array([1, 1, 0, 1, 0, 0], bool),
         "config": np.zeros(6, int)}
    rows = {tuple(ln.split()[:2]): ln.split() for ln in table(d, [0.5, 0.9])[1:]}
    assert rows[("folded_backward", "0.50")][2:6] == ["2", "2", "1", "50.0%"]
    assert rows[("folded_backward", "0.90")][2:6] == ["1", "1", "1", "100.0%"]
    assert rows[("not_a_grasp", "0.50")][2:5] == ["4", "3", "2"]        # backward, backward, hidden, unknown
    assert rows[("forward_visible", "0.50")][2:6] == ["0", "0", "0", "-"]
    assert " ".join(rows[("forward_hidden", "0.90")][6:]) == "[0, 0, 0, 1, 0]"
    r = subprocess.run([sys.executable, "scripts/locator_override.py", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode != 0 and "is not a dataset (no manifest.json)" in r.stderr, r.stderr


def test_locator_override_records_list_the_override_grasps(tmp_path):
    """scripts/locator_override.py --records: only grasps whose note names locator.override_p are
    listed, scored by what the free hand holds after them (the hands swap at a regrasp)."""
    import subprocess
    import sys

    note = "learned: folded_backward (p 0.90); the corner locator sees a free corner (p 0.97 >= locator.override_p)"
    a1 = {"cloth": "b", "method": "own", "seed": 7, "unfolded": True, "steps": [
        {"phase": "analyse", "action": "grasp", "side": "left", "note": note, "true": {"left": 3}, "pred": {"left": 1},
         "ok": True, "after": {"held_corners": [0, -1]}},                     # cloth off every corner
        {"phase": "regrasp", "action": "release", "note": "", "after": {"held_corners": [-1, 2]}},
        {"phase": "analyse", "action": "grasp", "side": "right", "note": note, "true": {"right": 1},
         "pred": {"right": 1}, "ok": True, "after": {"held_corners": [1, 2]}},  # arm 0 is free now: a corner
        {"phase": "analyse", "action": "grasp", "side": "right", "note": "learned: real_corner", "ok": True,
         "after": {"held_corners": [1, 2]}}]}
    a2 = {"cloth": "c", "method": "own", "seed": 8, "unfolded": False, "steps": []}
    f = tmp_path / "attempts.jsonl"
    f.write_text("".join(json.dumps(r) + "\n" for r in (a1, a2)))
    r = subprocess.run([sys.executable, "scripts/locator_override.py", "--records", str(f)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines()[1:-1]]
    assert rows == [["b", "7", "forward_hidden", "folded_backward", "off", "corner", "True"],
                    ["b", "7", "folded_backward", "folded_backward", "corner", "True"]], r.stdout
    assert r.stdout.splitlines()[-1] == "2 override grasps in 1 attempts; 1 held a corner"


def test_controller_benchmark_times_each_stage_once(tiny_dataset, capsys, load_script):
    """benchmarks/controller.py: every stage gets a row, no timed stage runs inside another (so the
    shares add up to at most the whole decision; a nesting is caught below), and the whole decision
    is at least its largest stage."""
    bc = load_script("benchmarks/controller.py")
    assert bc.main(["--dataset", str(tiny_dataset), "--frames", "3", "models=release"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == "stages run inside another (their time would count twice): none"
    rows = {ln[:24].strip(): [float(x.rstrip("%")) for x in ln[24:].split()] for ln in lines[2:-1]}
    assert list(rows) == [name for name, *_ in bc.STAGES] + ["whole decision"]
    shares = [v[2] for k, v in rows.items() if k != "whole decision"]
    assert sum(shares) <= 100.0 + 1e-6 and rows["whole decision"][2] == 100.0
    assert rows["edges (own model)"][0] > 0
    assert rows["whole decision"][0] >= max(v[0] for k, v in rows.items() if k != "whole decision")
    # the timers are gone again: the functions are the modules' own
    import edgenet.pipeline
    import edgenet.runtime
    import unfolding.corners
    import unfolding.policy
    import unfolding.statenet

    assert "probabilities" not in edgenet.runtime.OnnxPerception.__dict__
    assert edgenet.runtime.OnnxPerception.probabilities is edgenet.pipeline.EdgePipeline.probabilities
    assert unfolding.policy.analyse is unfolding.corners.analyse and unfolding.policy.locate is unfolding.corners.locate
    assert unfolding.statenet.lateral_input.__module__ == "unfolding.statenet"
    assert unfolding.statenet.lateral_input.__name__ == "lateral_input"

    # the nesting check itself: a timed stage called from inside another is named
    times, nested = {"outer": [0.0], "inner": [0.0]}, set()
    active: list = []
    inner = bc._wrap(times, "inner", lambda: 1, active, nested)
    outer = bc._wrap(times, "outer", lambda: inner() + 1, active, nested)
    assert outer() == 2 and inner() == 1 and nested == {("outer", "inner")} and active == []


def test_drive_controller_runs_the_release_through_the_controller_api(tmp_path, capsys, load_script):
    """scripts/drive_controller.py, the README's controller example: the release's controller acts
    on TowelEnv frames; it stops at --max-steps, writes one strip frame per decision, and refuses
    an unknown cloth with a message that names the choices."""
    import cv2

    dc = load_script("scripts/drive_controller.py")
    out = tmp_path / "strip.png"
    small = ["train_cloth.grid=[13,9]", "world.robot.patch_radius=0.06", "world.settle.max_time=1.0"]
    assert dc.main(["--cloth", "train", "--seed", "100000", "--max-steps", "2", "--out", str(out)] + small) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("step  1   analyse ") and lines[1].lstrip().startswith("-> ")
    assert "[ground truth: {'unfolded': " in lines[1]
    assert lines[2].startswith("step  2 ") and lines[3].lstrip().startswith("-> ")
    assert not any(ln.startswith("step  3 ") for ln in lines) and lines[-1] == f"frames: {out}"
    summary = [ln for ln in lines if ln.startswith("train seed 100000: ")]
    assert len(summary) == 1 and "2 actions sent, --max-steps 2 reached; ground truth: " in summary[0]
    img = cv2.imread(str(out))
    assert img is not None and img.shape[1] == 2 * img.shape[0]      # two 200 x 200 frames side by side
    assert not list(tmp_path.glob("*.tmp*"))
    assert dc.main(["--cloth", "z"]) == 2
    assert "--cloth must be one of ['a', 'b', 'c', 'd', 'train'], got 'z'" in capsys.readouterr().err
    assert dc.main(["--cloth", "a", "no_such_key=1"]) == 2
    assert "no_such_key" in capsys.readouterr().err
