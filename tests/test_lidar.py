"""Lidar: vectorised ray casting agrees with pymunk's segment_query_first; own body unseen; seeded noise."""

import math

import numpy as np
import pytest

from fleet_env import vehicle as vm
from fleet_env.sensors import Lidar, LidarConfig
from fleet_env.world import Box, Circle, Polygon, Scene, Segment, World

P = vm.VehicleParams()


def _random_scene(rng):
    obstacles = []
    for _ in range(rng.integers(3, 9)):
        kind = rng.integers(3)
        c = tuple(rng.uniform(-15, 15, 2))
        if kind == 0:
            obstacles.append(Box(c, tuple(rng.uniform(0.5, 4.0, 2)), float(rng.uniform(-3, 3))))
        elif kind == 1:
            obstacles.append(Circle(c, float(rng.uniform(0.3, 2.5))))
        else:
            ang = np.sort(rng.uniform(0, 2 * math.pi, rng.integers(3, 7)))
            r = rng.uniform(0.8, 2.5)
            pts = [(c[0] + r * math.cos(a), c[1] + r * math.sin(a)) for a in ang]
            try:
                obstacles.append(Polygon(tuple(pts)))
            except ValueError:  # degenerate draw (nearly collinear vertices)
                pass
    boundaries = tuple(
        Segment(tuple(rng.uniform(-18, 18, 2)), tuple(rng.uniform(-18, 18, 2)), float(rng.uniform(0.05, 0.6)))
        for _ in range(rng.integers(1, 4))
    )
    return Scene(obstacles=tuple(obstacles), boundaries=boundaries)


def _random_world(rng, n_vehicles):
    while True:
        world = World(_random_scene(rng), P)
        pose = np.column_stack([rng.uniform(-14, 14, (n_vehicles, 2)), rng.uniform(-math.pi, math.pi, n_vehicles)])
        try:
            world.reset(pose)
            return world
        except ValueError:
            continue


@pytest.mark.parametrize("seed", range(12))
def test_ranges_agree_with_pymunk_segment_query(seed):
    rng = np.random.default_rng(seed)
    world = _random_world(rng, n_vehicles=4)
    lidar = Lidar(LidarConfig(n_beams=90, max_range=25.0))
    ranges = lidar.scan(world.pose, P, world.geometry)
    origins, dirs = lidar.rays(world.pose, P)
    hits = 0
    for i in range(world.n_vehicles):
        for k in range(lidar.config.n_beams):
            start = origins[i]
            end = start + 25.0 * dirs[i, k]
            q = world.space.segment_query_first(tuple(start), tuple(end), 0.0, world.vehicle_filter(i))
            expected = 25.0 if q is None else q.alpha * 25.0
            hits += q is not None
            assert ranges[i, k] == pytest.approx(expected, abs=1e-9), (i, k)
    assert hits > 50  # the scenes are not empty


def test_own_body_is_never_seen_and_others_are():
    world = World(Scene(), P)
    world.reset([[0.0, 0.0, 0.0], [10.0, 0.0, math.pi / 2]])
    lidar = Lidar(LidarConfig(n_beams=8, max_range=20.0))
    r = lidar.scan(world.pose, P, world.geometry)
    # vehicle 0's beam 4 points along its heading (+x), at vehicle 1 (box 1.30 wide across the beam)
    assert lidar.bearings[4] == 0.0
    origin0 = vm.footprint_centres(world.pose, P)[0]
    assert r[0, 4] == pytest.approx(10.0 - 0.65 - origin0[0], abs=1e-12)
    others = np.delete(r[0], 4)
    assert np.all(others == 20.0)


def test_beams_are_relative_to_the_heading():
    scene = Scene(obstacles=(Box((0.0, 10.0), (4.0, 1.0)),))
    lidar = Lidar(LidarConfig(n_beams=4, max_range=30.0))  # bearings -pi, -pi/2, 0, pi/2
    for heading, beam in [(0.0, 3), (math.pi / 2, 2), (math.pi, 1)]:
        world = World(scene, P)
        world.reset([[-P.center_offset * math.cos(heading), -P.center_offset * math.sin(heading), heading]])
        r = lidar.scan(world.pose, P, world.geometry)[0]
        assert r[beam] == pytest.approx(9.5, abs=1e-12)
        assert np.sum(r < 30.0) == 1


def test_noise_comes_from_the_given_generator():
    world = World(Scene(obstacles=(Circle((5.0, 0.0), 1.0),)), P)
    world.reset([[0.0, 0.0, 0.0]])
    noisy = Lidar(LidarConfig(n_beams=16, max_range=8.0, noise_std=0.05))
    clean = Lidar(LidarConfig(n_beams=16, max_range=8.0))
    a = noisy.scan(world.pose, P, world.geometry, np.random.default_rng(3))
    b = noisy.scan(world.pose, P, world.geometry, np.random.default_rng(3))
    c = noisy.scan(world.pose, P, world.geometry, np.random.default_rng(4))
    ideal = clean.scan(world.pose, P, world.geometry)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all((a >= 0) & (a <= 8.0))
    assert 0.01 < np.std(a - ideal) < 0.1
    with pytest.raises(ValueError, match="Generator"):
        noisy.scan(world.pose, P, world.geometry)


def test_field_of_view_and_config_errors():
    assert Lidar(LidarConfig(n_beams=3, fov=math.pi)).bearings.tolist() == pytest.approx([-math.pi / 2, 0, math.pi / 2])
    with pytest.raises(ValueError, match="n_beams"):
        LidarConfig(n_beams=0)
    with pytest.raises(ValueError, match="fov"):
        LidarConfig(fov=7.0)
    with pytest.raises(ValueError, match="max_range"):
        LidarConfig(max_range=-1.0)
    with pytest.raises(ValueError, match="noise_std"):
        LidarConfig(noise_std=-0.1)


def test_sensor_subsets_reuse_nothing_stale():
    """One Lidar scanning with changing sensor subsets (contiguous, not, a mutated array, a range) gives
    each time the rows of the full scan."""
    rng = np.random.default_rng(7)
    world = _random_world(rng, n_vehicles=5)
    lidar = Lidar(LidarConfig(n_beams=24, max_range=25.0))
    full = Lidar(LidarConfig(n_beams=24, max_range=25.0)).scan(world.pose, P, world.geometry)
    chosen = np.array([0, 2, 4])
    for sensors in ([1, 2], chosen, range(2, 5), None, (3,)):
        rows = np.arange(5) if sensors is None else np.asarray(sensors)
        np.testing.assert_allclose(lidar.scan(world.pose, P, world.geometry, sensors=sensors), full[rows], rtol=0, atol=1e-12)
    chosen[:] = [4, 1, 3]  # the same array object, other sensors
    np.testing.assert_allclose(lidar.scan(world.pose, P, world.geometry, sensors=chosen), full[[4, 1, 3]], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="sensors"):
        lidar.scan(world.pose, P, world.geometry, sensors=[5])


def test_one_lidar_over_moving_vehicles_equals_fresh_scans():
    """The work buffers a Lidar reuses between scans carry nothing over: scanning a moving world with one
    Lidar gives what a new Lidar gives at every step."""
    rng = np.random.default_rng(11)
    world = _random_world(rng, n_vehicles=4)
    cfg = LidarConfig(n_beams=32, max_range=20.0)
    lidar = Lidar(cfg)
    sensors = range(1, 4)
    for _ in range(40):
        world.step(rng.uniform(0.0, 2.0, 4), rng.uniform(-0.5, 0.5, 4))
        np.testing.assert_array_equal(
            lidar.scan(world.pose, P, world.geometry, sensors=sensors),
            Lidar(cfg).scan(world.pose, P, world.geometry, sensors=sensors),
        )


def _bound_lidar(cfg, worlds, n):
    """A Lidar bound to one copy per world (vehicles 1 .. n - 1 sensing) and the worlds' (z, u) arrays."""
    lidar = Lidar(cfg)
    lidar.bind(len(worlds), P, n, range(1, n))
    for c, w in enumerate(worlds):
        lidar.set_scene(c, w.geometry)
    pose = np.stack([w.pose for w in worlds])
    return lidar, pose[..., 0] + 1j * pose[..., 1], np.exp(1j * pose[..., 2])


def test_many_copies_at_once_equal_each_copy_alone():
    """A Lidar bound to many copies, every copy with its own scene and vehicles: all copies at once, and a
    scattered subset, give each copy's own scan; after a copy is given a smaller scene, what its old scene
    had beyond the new one's is never seen (each copy casts against its own count of the padded rows)."""
    rng = np.random.default_rng(3)
    K, n = 70, 3
    worlds = [_random_world(rng, n_vehicles=n) for _ in range(K)]
    cfg = LidarConfig(n_beams=12, max_range=12.0)
    lidar, z, u = _bound_lidar(cfg, worlds, n)
    alone = np.stack([Lidar(cfg).scan(w.pose, P, w.geometry, sensors=range(1, n)) for w in worlds])
    np.testing.assert_allclose(lidar.measure(z, u, None, None), alone, rtol=0, atol=1e-12)
    some = np.array([K - 1, 0, 64, 7])
    np.testing.assert_allclose(lidar.measure(z[some], u[some], some, None), alone[some], rtol=0, atol=1e-12)
    big = max(range(K), key=lambda c: len(worlds[c].geometry.segments) + len(worlds[c].geometry.circles))
    empty = World(Scene(), P)
    empty.reset(worlds[big].pose)
    lidar.set_scene(big, empty.geometry)
    got = lidar.measure(z[[big]], u[[big]], np.array([big]), None)[0]
    np.testing.assert_allclose(got, Lidar(cfg).scan(empty.pose, P, empty.geometry, sensors=range(1, n)), rtol=0, atol=1e-12)
    assert not np.array_equal(got, alone[big])  # (the old scene was in sight)


def test_a_single_circle_in_many_copies_is_seen():
    """Copies whose scene holds one circle (with the lidar culling circles, and the sensors picked out of
    the vehicle arrays): each copy's ranges are its own scan's (a regression: an array laid out by numpy
    as the inputs were could not be viewed as real pairs)."""
    K, n = 6, 3
    scenes = [Scene(obstacles=(Circle((4.0 + c, 1.0), 1.0),) + tuple(Circle((-30.0 - 3 * j, 0.0), 0.5) for j in range(5))) for c in range(K)]
    worlds = []
    for sc in scenes:
        w = World(sc, P)
        w.reset([[0.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, -4.0, 0.3]])
        worlds.append(w)
    cfg = LidarConfig(n_beams=8, max_range=9.0)
    lidar, z, u = _bound_lidar(cfg, worlds, n)
    got = lidar.measure(z, u, None, None)
    for c, w in enumerate(worlds):
        np.testing.assert_allclose(got[c], Lidar(cfg).scan(w.pose, P, w.geometry, sensors=range(1, n)), rtol=0, atol=1e-12)
    assert (got < cfg.max_range).any()
