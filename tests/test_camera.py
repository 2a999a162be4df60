import numpy as np
import pytest

from clothsim.camera import apply_noise, backproject, intrinsics, look_at, project
from clothsim.edges import check_depth, depth_filter, edge_set


def test_project_backproject_roundtrip():
    cam = {"width": 512, "height": 424, "fx": 365.5, "fy": 365.5}
    K = intrinsics(cam)
    T = look_at([0.3, -1.0, 0.8], [0, 0, 0.7])
    pts = np.random.default_rng(0).uniform([-0.3, -0.2, 0.4], [0.3, 0.3, 1.0], (50, 3))
    uv, z = project(pts, K, T)
    assert (z > 0).all()
    np.testing.assert_allclose(backproject(uv, z, K, T), pts, atol=1e-9)
    # the camera looks at its target: the target projects to the principal point
    uv0, _ = project(np.array([[0, 0, 0.7]]), K, T)
    np.testing.assert_allclose(uv0[0], K[:2, 2], atol=1e-9)


def test_held_pixel_projects_the_presenting_hand_of_the_stored_view():
    """clothsim.dataset.held_pixel: gripper 0's position in view v, through that view's camera."""
    from clothsim.dataset import held_pixel

    cam = {"width": 512, "height": 424, "fx": 365.5, "fy": 365.5}
    K = intrinsics(cam)
    Ts = [look_at([0.3, -1.0, 0.8], [0, 0, 0.7]), look_at([-0.5, -0.9, 0.9], [0, 0, 0.6])]
    poses = np.zeros((2, 2, 7), np.float32)
    poses[0, 0, :3], poses[1, 0, :3] = [0.05, 0.0, 0.9], [-0.1, 0.1, 0.85]
    poses[:, 1, :3] = [0.4, 0.4, 0.4]                       # the free hand: not the one projected
    c = {"gripper_poses": poses, "intrinsics": np.stack([K, K]).astype(np.float32),
         "extrinsics": np.stack(Ts).astype(np.float32)}
    for v in range(2):
        want = project(poses[v, :1, :3].astype(float), K, Ts[v])[0][0]
        np.testing.assert_allclose(held_pixel(c, v), want, atol=1e-3)
    assert not np.allclose(held_pixel(c, 0), held_pixel(c, 1))


def test_rendered_depth_agrees_with_projection(tiny_cfg):
    """The mesh projected with (K, T_wc) lands where MuJoCo renders it, at the rendered depth."""
    from clothsim.params import cloth_params
    from clothsim.world import World

    cfg = tiny_cfg("camera.width=256", "camera.height=212", "camera.fx=182.75", "camera.fy=182.75")
    w = World(cloth_params(cfg["cloth"]), cfg["world"], cfg["camera"])
    try:
        T = look_at([0, 0, w.scene.verts[:, 2].mean() + 0.8], [0, 0, 0], up=(0, 1, 0))
        w.camera.set_pose(T, w.scene.data)
        d = w.camera.render_depth(w.scene.data)
        inner = w.scene.index[1:-1, 1:-1].ravel()  # interior vertices, away from the silhouette
        uv, z = project(w.scene.verts[inner], w.camera.K, T)
        got = d[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)]
        # the drawn flex sits `radius` in front of the mesh
        np.testing.assert_allclose(got, z - w.cloth.radius, atol=2e-3)
    finally:
        w.close()


def _noise_cfg(**kw):
    n = {"enabled": True, "axial": [1.5e-3, -0.5e-3, 0.3e-3], "discontinuity": 0.03, "p_flying": 0.0,
         "p_dropout": 0.0, "p_random_dropout": 0.0, "quantum": 1e-3}
    n.update(kw)
    return {"min_range": 0.5, "max_range": 4.5, "noise": n}


def test_axial_noise_grows_with_distance_and_is_quantised():
    rng = np.random.default_rng(0)
    cfg = _noise_cfg()
    sig = []
    for z in (1.0, 3.0):
        d = apply_noise(np.full((200, 200), z, np.float32), rng, cfg)
        mm = d * 1000
        np.testing.assert_allclose(mm, np.round(mm), atol=1e-3)  # integer millimetres
        sig.append(float(np.std(d - z)))
    c0, c1, c2 = cfg["noise"]["axial"]
    for s, z in zip(sig, (1.0, 3.0)):
        expect = np.sqrt((c0 + c1 * z + c2 * z * z) ** 2 + 1e-6 / 12)  # + quantisation
        assert abs(s - expect) / expect < 0.1
    assert sig[1] > 1.5 * sig[0]


def test_missing_and_out_of_range_pixels_are_zero():
    rng = np.random.default_rng(1)
    d = np.full((50, 50), 1.0, np.float32)
    d[:, :10] = 0.0      # nothing there
    d[:, 40:] = 4.6      # beyond range
    out = apply_noise(d, rng, _noise_cfg())
    assert (out[:, :10] == 0).all() and (out[:, 40:] == 0).all()
    assert (out[:, 12:38] > 0).all()


def test_flying_pixels_and_dropouts_only_at_discontinuities():
    rng = np.random.default_rng(2)
    d = np.full((100, 100), 2.0, np.float32)
    d[30:70, 30:70] = 1.0  # a near square in front of a wall
    out = apply_noise(d, rng, _noise_cfg(p_flying=0.5, p_dropout=0.3))
    changed = (np.abs(out - d) > 0.02)
    edge = np.zeros_like(changed)
    edge[28:72, 28:72] = True
    edge[32:68, 32:68] = False
    assert changed.sum() > 50
    assert not (changed & ~edge).any()
    assert ((out == 0) & edge).sum() > 0


def test_check_depth_rejects_bad_frames():
    with pytest.raises(ValueError, match="NaN or inf"):
        check_depth(np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError, match="2D"):
        check_depth(np.zeros((2, 2, 2)))
    with pytest.raises(TypeError, match="float"):
        check_depth(np.zeros((4, 4), np.uint16))
    with pytest.raises(TypeError, match="numpy array"):
        check_depth([[1.0]])


def test_depth_filter_and_canny_edge_set():
    d = np.full((80, 80), 3.0, np.float32)   # far wall: filtered out
    d[20:60, 20:60] = 1.0                      # the cloth near the end effector
    f = depth_filter(d, z_ee=1.0, gamma=0.3)
    assert (f[d == 3.0] == 0).all() and (f[20:60, 20:60] == 1.0).all()
    vd = edge_set(d, 1.0, 0.3, 30, 60)
    ys, xs = np.nonzero(vd)
    assert len(ys) > 100
    # edges lie on the square's outline, none inside or far outside
    assert ((np.minimum.reduce([abs(ys - 20), abs(ys - 59), abs(xs - 20), abs(xs - 59)])) <= 1).all()
