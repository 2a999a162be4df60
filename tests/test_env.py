import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from clothsim.env import ACTIONS, TowelEnv


@pytest.fixture
def env(tiny_cfg):
    e = TowelEnv(tiny_cfg("world.robot.patch_radius=0.06", "world.env.max_steps=3"))
    yield e
    e.close()


def test_passes_gymnasium_env_checker(env):
    check_env(env, skip_render_check=True)


def test_reset_is_seeded_and_observation_is_what_a_robot_has(env):
    o1, i1 = env.reset(seed=5)
    o2, i2 = env.reset(seed=5)
    assert set(o1) == {"depth", "intrinsics", "extrinsics", "gripper_poses", "grippers_closed", "settled"}
    for k in o1:
        np.testing.assert_array_equal(o1[k], o2[k])
    assert o1["grippers_closed"].tolist() == [1, 0]   # the towel hangs from gripper 0
    assert o1["depth"].dtype == np.float32 and (o1["depth"] >= 0).all() and (o1["depth"] > 0).any()
    # ground truth is for scoring and lives in info, never in the observation
    assert "ground_truth" in i1 and i1["ground_truth"]["held_corner"] >= 0
    o3, _ = env.reset(seed=6)
    assert not np.array_equal(o1["depth"], o3["depth"])


def test_actions_run_and_report(env):
    obs, info = env.reset(seed=1)
    far = {"type": ACTIONS.index("grasp"), "arm": 1, "target": np.array([0.7, -0.7, 0.2], np.float32),
           "path": np.zeros((8, 3), np.float32), "angle": np.zeros(1, np.float32)}
    obs, r, term, trunc, info = env.step(far)
    assert info["action"] == "grasp" and not info["ok"] and "no cloth" in info["message"]
    rot = dict(far, type=ACTIONS.index("rotate"), arm=0, angle=np.array([0.5], np.float32))
    obs, r, term, trunc, info = env.step(rot)
    assert info["ok"] and not term
    # Wait moves nothing: the grippers stay where they were, and the settled flag is the settle's
    wait = dict(far, type=ACTIONS.index("wait"), arm=0)
    before = obs["gripper_poses"].copy()
    obs, r, term, trunc, info = env.step(wait)
    assert info["action"] == "wait" and info["ok"] and not term
    np.testing.assert_allclose(obs["gripper_poses"], before, atol=1e-6)
    assert obs["settled"].tolist() == [int(info["settled"])]
    rel = dict(far, type=ACTIONS.index("release"), arm=0)
    obs, r, term, trunc, info = env.step(rel)
    assert term  # nothing holds the towel any more: it fell


def test_settled_flag_says_when_the_settle_ran_out(tiny_cfg):
    # a settle shorter than its hold time never comes to rest: every frame is flagged as moving
    e = TowelEnv(tiny_cfg("world.settle.max_time=0.1", "world.settle.hold_time=0.3"))
    try:
        obs, info = e.reset(seed=0)
        assert obs["settled"].tolist() == [0] and info["settled"] is False
        wait = {"type": ACTIONS.index("wait"), "arm": 1}
        obs, _, _, _, info = e.step(wait)
        assert obs["settled"].tolist() == [0] and info["settled"] is False
    finally:
        e.close()


def test_step_limit_truncates(env):
    env.reset(seed=2)
    a = {"type": ACTIONS.index("shake"), "arm": 0, "target": np.zeros(3, np.float32),
         "path": np.zeros((8, 3), np.float32), "angle": np.zeros(1, np.float32)}
    flags = [env.step(a)[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_bad_action_type_is_rejected(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action type must be in"):
        env.step({"type": 99, "arm": 0})
