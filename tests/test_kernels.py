"""The compiled kernels (fleet_env._jit): with NUMBA_DISABLE_JIT=1 the same code runs as plain Python (the
debugging path) and gives the same episode; the neighbours kernel by hand (the lidar's and the clock's are
checked in test_lidar.py and test_clock.py against pymunk and finite differences)."""

import os
import subprocess
import sys

import numpy as np

EPISODE = """
import sys
import numpy as np
import fleet_env

env = fleet_env.parallel_env("random", scenario_options={"n_followers": 3, "field_obstacles": 8})
obs, _ = env.reset(seed=5)
rng = np.random.default_rng(0)
rows = []
for _ in range(25):
    obs, rewards, _, _, infos = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
    rows.append(np.concatenate([np.concatenate([obs[a], [rewards[a]]]) for a in sorted(obs)]))
np.save(sys.argv[1], np.array(rows))
"""


def test_the_plain_python_path_gives_the_compiled_episode(tmp_path):
    """A short `random` episode (3 followers, obstacles in lidar range) under random actions, run once
    compiled and once with NUMBA_DISABLE_JIT=1 in a fresh interpreter: observations (the lidar included)
    and rewards equal to 1e-9."""
    runs = {}
    for name, flag in (("compiled", "0"), ("python", "1")):
        out = tmp_path / f"{name}.npy"
        env = dict(os.environ, NUMBA_DISABLE_JIT=flag)
        subprocess.run([sys.executable, "-c", EPISODE, str(out)], check=True, env=env, timeout=300)
        runs[name] = np.load(out)
    assert runs["compiled"].shape == runs["python"].shape and len(runs["compiled"]) == 25
    np.testing.assert_allclose(runs["python"], runs["compiled"], rtol=0, atol=1e-9)
    import fleet_env

    lidar = fleet_env.parallel_env("random", scenario_options={"n_followers": 3}).observation_layout["lidar"]
    block = runs["compiled"].shape[1] // 3
    seen = np.concatenate([runs["compiled"][:, f * block :][:, lidar] for f in range(3)], axis=1)
    assert seen.min() < seen.max()  # (the beams hit something: the kernel's path was taken)


def test_neighbours_by_hand():
    """Leader at the origin heading +x at 1 m/s, straight; follower 1 at (0, -4) heading +y (pi/2), still;
    follower 2 at (-4, 0) heading +x at 1 m/s, steering so that tan(gamma) / l_b = 0.5: every footprint
    centre 1 m ahead of its rear axle. Seen from follower 1 (its frame: x along +y world), the leader's
    centre (1, 0) - (0, -3) = (1, 3) world is (3, -1); follower 2's (-3, 0) - (0, -3) = (-3, 3) world is
    (3, 3); nearest first: leader (sqrt 10), then follower 2 (sqrt 18), then the missing rows. Follower 2's
    centre velocity: (1, 0.5 * 1 * 1) world (v along x, omega x offset along +y)."""
    import math

    from fleet_env.neighbours import neighbours

    wheelbase, off = 2.0, 1.0
    z = np.array([[0.0 + 0j, 0.0 - 4j, -4.0 + 0j]])
    u = np.exp(1j * np.array([[0.0, math.pi / 2, 0.0]]))
    v = np.array([[1.0, 0.0, 1.0]])
    gamma = np.array([[0.0, 0.0, math.atan(0.5 * wheelbase)]])
    out, nearest = neighbours(z, u, v, gamma, off, wheelbase, k=3, missing=30.0)
    rows = out[0, 0].reshape(3, 4)
    np.testing.assert_allclose(rows[0], [3.0, -1.0, 0.0, -1.0], atol=1e-12)  # the leader: velocity (1, 0) world -> (0, -1)
    np.testing.assert_allclose(rows[1], [3.0, 3.0, 0.5, -1.0], atol=1e-12)  # follower 2: (1, 0.5) world -> (0.5, -1)
    np.testing.assert_array_equal(rows[2], [30.0, 0.0, 0.0, 0.0])
    assert abs(nearest[0, 0] - math.sqrt(10.0)) < 1e-12
    # from follower 2 (frame = world): the leader's centre (1, 0) - (-3, 0) = (4, 0), follower 1's (0, -3) - (-3, 0) = (3, -3)
    rows2 = out[0, 1].reshape(3, 4)
    np.testing.assert_allclose(rows2[0, :2], [4.0, 0.0], atol=1e-12)  # 4 < sqrt 18
    np.testing.assert_allclose(rows2[1, :2], [3.0, -3.0], atol=1e-12)
    # a tie: two vehicles at the same distance come lower index first
    z_tie = np.array([[0.0 + 5j, 0.0 + 0j, 0.0 - 5j]])
    out_tie, _ = neighbours(z_tie, np.ones((1, 3), dtype=complex), np.zeros((1, 3)), np.zeros((1, 3)), off, wheelbase, k=2, missing=30.0)
    np.testing.assert_allclose(out_tie[0, 0].reshape(2, 4)[:, 1], [5.0, -5.0], atol=1e-12)  # the leader (index 0) first


def test_target_terms_in_the_follower_frame_by_hand():
    """SPEC 5's e_x, e_y (the target in the follower's frame), the heading error, d, cos e_theta, and a
    previewed point through the same map."""
    from fleet_env.frames import in_frames

    origin = np.array([[[1.0, 2.0, np.pi / 2]]])  # at (1, 2), heading +y
    target = np.array([[[1.0, 4.0, np.pi]]])  # 2 m straight ahead, heading -x
    path = np.array([[[[0.0, 2.0], [1.0, 2.0]]]])  # 1 m to the left of the follower, and the follower's own point
    error, heading, rel, distance, cos_heading = in_frames(origin, target, path)
    np.testing.assert_allclose([error[0, 0].real, error[0, 0].imag], [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose([heading[0, 0], distance[0, 0], cos_heading[0, 0]], [np.pi / 2, 2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rel[0, 0], [1j, 0.0], atol=1e-12)


def test_ellipses_in_vehicle_frames_by_hand():
    """The centre offset turned into the vehicle's frame, the orientation wrapped to [-pi/2, pi/2), and rows
    past a world's obstacles zero."""
    from fleet_env.control.ellipses import frames_batch

    centres = np.array([[3.0 + 1.0j, 9.0 + 9.0j]])
    shapes = np.array([[[2.0, 1.0, 0.3], [5.0, 5.0, 0.0]]])
    z, theta = np.array([[1.0 + 1.0j]]), np.array([[np.pi / 2]])
    out = frames_batch(centres, shapes, z, theta, count=np.array([1]))
    np.testing.assert_allclose(out[0, 0, 0], [0.0, -2.0, 2.0, 1.0, 0.3 - np.pi / 2], atol=1e-12)
    np.testing.assert_array_equal(out[0, 0, 1], 0.0)
    full = frames_batch(centres, shapes, z, theta)
    np.testing.assert_allclose(full[0, 0, 1, :2], [8.0, -8.0], atol=1e-12)
    np.testing.assert_allclose(full[0, 0, 1, 4], -np.pi / 2, atol=1e-12)  # 0 - pi/2: the interval's closed end


def test_flat_args_broadcasts_leading_axes_and_keeps_each_values_own():
    from fleet_env._jit import flat_args

    shape, (e, v, p) = flat_args((np.zeros((3, 1, 5)), 2.0, np.ones((4, 2))), (1, 0, 1))
    assert shape == (3, 4) and e.shape == (12, 5) and v.shape == (12,) and p.shape == (12, 2)
    assert all(a.flags.c_contiguous and a.dtype == np.float64 for a in (e, v, p)) and (v == 2.0).all()
    shape, (x,) = flat_args((1.5,))
    assert shape == () and x.shape == (1,)
