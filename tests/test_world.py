"""The pymunk world: contacts through on_collision, collision response (hold), rebuild on reset."""

import math

import numpy as np
import pymunk
import pytest

from fleet_env import vehicle as vm
from fleet_env.world import Box, Circle, Polygon, Scene, Segment, World

P = vm.VehicleParams(actuator=vm.ActuatorLimits(None, None))  # eq. (1) as printed: no actuator limits


def _overlapping(world):
    """Pairs (vehicle, thing) whose shapes overlap at the current poses, by pymunk's own query."""
    found = []
    for i, shape in enumerate(world._shapes):
        for hit in world.space.shape_query(shape):
            if hit.contact_point_set.points and min(p.distance for p in hit.contact_point_set.points) < -1e-9:
                found.append((i, getattr(hit.shape, "obstacle_id", None), getattr(hit.shape, "vehicle_id", None)))
    return found


def test_vehicle_driving_into_a_box_is_held_outside_it():
    world = World(Scene(obstacles=(Box((10.0, 0.0), (2.0, 4.0)),)), P)
    world.reset([[0.0, 0.0, 0.0]])
    held_at = None
    for k in range(60):
        result = world.step([2.5], [0.0])
        assert _overlapping(world) == []
        if result.contacts:
            assert result.held[0]
            c = result.contacts[0]
            assert (c.kind, c.vehicle, c.other) == ("obstacle", 0, 0)
            assert 8.9 <= c.point[0] <= 9.3  # the box's near face is at x = 9
            assert world.v[0] == 0.0 and world.gamma[0] == 0.0
            held_at = world.pose[0].copy() if held_at is None else held_at
            np.testing.assert_array_equal(world.pose[0], held_at)  # stays at its last free pose
    assert held_at is not None
    front = held_at[0] + P.length - P.rear_overhang
    assert 9.0 - 0.25 - 1e-9 <= front <= 9.0  # within one step's travel of the face, not inside


def test_free_motion_matches_the_kinematic_model_and_the_bodies():
    world = World(Scene(), P)
    pose = np.array([[0.0, 0.0, 0.0], [0.0, 10.0, 1.0]])
    world.reset(pose)
    expected = pose
    for k in range(100):
        result = world.step([2.0, 1.0], [0.3, -0.2])
        expected, *_ = vm.step(expected, np.zeros(2), np.zeros(2), [2.0, 1.0], [0.3, -0.2], P, world.dt)
        assert not result.contacts and not result.held.any()
    np.testing.assert_array_equal(world.pose, expected)
    for i in range(2):
        bx, by, ba = (*world._bodies[i].position, world._bodies[i].angle)
        assert (bx, by) == pytest.approx(tuple(expected[i, :2]), abs=1e-9)
        assert float(vm.wrap_angle(ba - expected[i, 2])) == pytest.approx(0.0, abs=1e-9)


def test_vehicle_vehicle_contact_reports_both_and_holds_them():
    world = World(Scene(), P)
    world.reset([[0.0, 0.0, 0.0], [6.0, 0.0, math.pi]])  # head-on, fronts 2.4 m apart
    contacts = []
    for _ in range(20):
        result = world.step([2.0, 2.0], [0.0, 0.0])
        assert _overlapping(world) == []
        contacts += result.contacts
    pairs = {(c.vehicle, c.other) for c in contacts if c.kind == "vehicle"}
    assert pairs == {(0, 1), (1, 0)}
    assert world.v.tolist() == [0.0, 0.0]


def test_rear_end_chain_is_resolved_without_overlap():
    """A held vehicle's old spot can block the one behind it: that one is held too."""
    world = World(Scene(obstacles=(Box((5.0, 0.0), (1.0, 1.0)),)), P)
    world.reset([[2.0, 0.0, 0.0], [-0.02, 0.0, 0.0]])  # vehicle 1 right behind vehicle 0
    for _ in range(10):
        world.step([2.5, 2.5], [0.0, 0.0])
        assert _overlapping(world) == []


def test_road_boundaries_and_circles_and_polygons_are_obstacles():
    scene = Scene(
        obstacles=(Circle((0.0, 8.0), 1.0), Polygon(((7.0, -1.0), (9.0, 0.0), (7.0, 1.0)))),
        boundaries=Scene.boundary_polyline([(-5.0, -3.0), (5.0, -3.0)]),
    )
    for start, gamma, other in [((0.0, 0.0, math.pi / 2), 0.0, 0), ((0.0, 0.0, 0.0), 0.0, 1), ((0.0, 0.0, -math.pi / 2), 0.0, 2)]:
        world = World(scene, P)
        world.reset([start])
        hits = []
        for _ in range(60):
            hits += world.step([2.5], [gamma]).contacts
            assert _overlapping(world) == []
        assert hits and {c.other for c in hits} == {other}


def test_space_is_rebuilt_on_reset():
    world = World(Scene(obstacles=(Box((3.0, 0.0), (1.0, 1.0)),)), P)
    world.reset([[0.0, 0.0, 0.0]])
    first = world.space
    for _ in range(10):
        world.step([2.5], [0.0])
    world.reset([[0.0, 0.0, 0.0]])
    assert world.space is not first
    np.testing.assert_array_equal(world.pose, [[0.0, 0.0, 0.0]])


def test_start_inside_an_obstacle_or_another_vehicle_is_an_error():
    world = World(Scene(obstacles=(Box((0.5, 0.0), (1.0, 1.0)),)), P)
    with pytest.raises(ValueError, match="vehicle 0 starts inside obstacle 0"):
        world.reset([[0.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="vehicle 0 starts overlapping vehicle 1"):
        World(Scene(), P).reset([[0.0, 10.0, 0.0], [0.5, 10.0, 0.0]])


def test_bad_scene_and_commands():
    with pytest.raises(ValueError, match="Box.size"):
        Box((0, 0), (-1, 1))
    with pytest.raises(ValueError, match="Circle.radius"):
        Circle((0, 0), 0.0)
    with pytest.raises(ValueError, match="convex"):
        Polygon(((0, 0), (2, 0), (1, 0.2), (2, 2), (0, 2)))
    with pytest.raises(ValueError, match="Segment.a"):
        Segment((float("nan"), 0), (1, 0))
    with pytest.raises(ValueError, match=r"obstacles\[0\]"):
        Scene(obstacles=("box",))
    world = World(Scene(), P)
    with pytest.raises(RuntimeError, match="reset"):
        world.step([1.0], [0.0])
    world.reset([[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]])
    with pytest.raises(ValueError, match=r"vehicle\(s\) \[1\]"):
        world.step([1.0, float("nan")], [0.0, 0.0])


def test_polygon_winding_is_normalised():
    cw = Polygon(((0, 0), (0, 1), (1, 1), (1, 0)))
    ccw = Polygon(((0, 0), (1, 0), (1, 1), (0, 1)))
    assert set(cw.vertices) == set(ccw.vertices)
    pts = np.asarray(cw.vertices)
    e = np.roll(pts, -1, 0) - pts
    assert np.all(e[:, 0] * np.roll(e, -1, 0)[:, 1] - e[:, 1] * np.roll(e, -1, 0)[:, 0] > 0)


def test_own_filter_excludes_own_body():
    world = World(Scene(), P)
    world.reset([[0.0, 0.0, 0.0]])
    hit_all = world.space.segment_query_first((0.8, 0.0), (20.0, 0.0), 0.0, pymunk.ShapeFilter())
    hit_filtered = world.space.segment_query_first((0.8, 0.0), (20.0, 0.0), 0.0, world.vehicle_filter(0))
    assert hit_all is not None and hit_filtered is None


def test_bodies_stay_on_the_exact_poses_over_a_long_run_with_contacts():
    """Bodies are driven by velocities computed from the pose arrays (never read back): over thousands of
    steps, with contacts and holds, every body still sits on its exact pose to rounding."""
    scene = Scene(obstacles=(Box((8.0, 0.0), (2.0, 6.0)), Circle((-6.0, 4.0), 1.5)))
    world = World(scene, P)
    world.reset([[0.0, 0.0, 0.0], [0.0, 4.0, 1.0], [-3.0, -4.0, -2.0]])
    rng = np.random.default_rng(11)
    held = 0
    for _ in range(3000):
        result = world.step(rng.uniform(0.0, P.v_max, 3), rng.uniform(-P.gamma_max, P.gamma_max, 3))
        held += int(result.held.sum())
        for i in range(3):
            bx, by, ba = (*world._bodies[i].position, world._bodies[i].angle)
            assert abs(bx - world.pose[i, 0]) < 1e-9 and abs(by - world.pose[i, 1]) < 1e-9
            assert abs(float(vm.wrap_angle(ba - world.pose[i, 2]))) < 1e-9
    assert held > 0  # the run did exercise the hold path


def test_all_finite_catches_nan_inf_and_survives_overflowing_sums():
    from fleet_env._validate import all_finite

    assert all_finite(np.array([1.0, -2.0, 0.0]))
    assert all_finite(np.array([1e308, 1e308]))  # the sum overflows; every entry is still finite
    assert not all_finite(np.array([1.0, np.nan]))
    assert not all_finite(np.array([[np.inf, -np.inf]]))
    assert not all_finite(np.array([1e308, np.inf]))


def test_finite_floats_for_lists():
    from fleet_env._validate import finite_floats

    assert finite_floats([1.0, -2.0, 0.0]) and finite_floats([1e308, 1e308])  # overflowing sum, finite entries
    assert not finite_floats([1.0, math.nan]) and not finite_floats([math.inf, -math.inf])
    assert not finite_floats(["1.0", 2.0])  # not numbers: the caller's array path reports it


def test_commands_as_lists_equal_commands_as_arrays_and_are_checked():
    """The env hands the world lists of floats; they move the vehicles exactly as arrays do, and a
    non-finite entry is still reported with the vehicle's index."""
    scene = Scene(obstacles=(Box((20.0, 0.0), (2.0, 2.0)),))
    a, b = World(scene, P), World(scene, P)
    start = [[0.0, 0.0, 0.0], [-6.0, 3.0, 0.1], [-6.0, -3.0, -0.1]]
    a.reset(start), b.reset(start)
    rng = np.random.default_rng(2)
    for _ in range(200):
        v, g = rng.uniform(-0.5, 3.0, 3), rng.uniform(-1.0, 1.0, 3)
        a.step(v, g)
        b.step(v.tolist(), g.tolist())
        np.testing.assert_array_equal(a.pose, b.pose)
        np.testing.assert_array_equal(a.v, b.v)
    with pytest.raises(ValueError, match=r"vehicle\(s\) \[1\]"):
        b.step([1.0, math.nan, 1.0], [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="could not convert"):
        b.step([1.0, "fast", 1.0], [0.0, 0.0, 0.0])


def test_worlds_sharing_a_space_never_touch_and_move_as_alone():
    """Worlds in one SharedSpace, at the same coordinates (one with a box in its way, one empty, one with
    two vehicles driving into each other), give exactly the contacts and poses each gives alone; a world
    reset in its slot replaces the old one's shapes."""
    from fleet_env.world import SharedSpace

    scenes = [Scene(obstacles=(Box((6.0, 0.0), (2.0, 4.0)),)), Scene(), Scene()]
    starts = [[[0.0, 0.0, 0.0], [0.0, 6.0, 0.0]], [[0.0, 0.0, 0.0], [0.0, 6.0, 0.0]], [[0.0, 0.0, 0.0], [9.0, 0.5, math.pi]]]
    shared = SharedSpace(vm.T_S)
    together = [World(sc, P, shared=shared, slot=j) for j, sc in enumerate(scenes)]
    alone = [World(sc, P) for sc in scenes]
    for w, a, st in zip(together, alone, starts):
        w.reset(st)
        a.reset(st)
    v, g = np.array([2.5, 2.0]), np.array([0.0, 0.1])
    contacts = set()
    for _ in range(40):
        new = [vm.step(w.pose, w.v, w.gamma, v, g, P, w.dt) for w in together]
        got = shared.move(*(np.stack([n[i] for n in new]) for i in range(3)))
        for j, (w, a) in enumerate(zip(together, alone)):
            want = a.step(v, g)
            mine = got[j].contacts if j in got else []  # (only the worlds with a contact report)
            assert [(c.kind, c.vehicle, c.other) for c in mine] == [(c.kind, c.vehicle, c.other) for c in want.contacts]
            contacts |= {(j, c.kind) for c in want.contacts}
            np.testing.assert_array_equal(w.pose, a.pose)
    assert contacts == {(0, "obstacle"), (2, "vehicle")}  # the box and the head-on pair, nothing across worlds
    with pytest.raises(RuntimeError, match="together"):
        together[1].move(together[1].pose, together[1].v, together[1].gamma)
    fresh = World(Scene(), P, shared=shared, slot=0)  # slot 0 anew: the box is gone
    fresh.reset(starts[0])
    assert len(shared.space.shapes) == 3 * 2 + 0  # three worlds' vehicles, no obstacle left


def test_a_shared_space_holds_only_its_live_worlds():
    """Worlds replaced in their slots again and again (with steps between): the Space holds exactly the
    live worlds' bodies and shapes, and nothing hangs on its own static body (pymunk keeps every shape
    ever attached there, so a shared Space would grow episode after episode)."""
    from fleet_env.world import SharedSpace

    rng = np.random.default_rng(4)
    shared = SharedSpace(vm.T_S)
    start = [[0.0, 0.0, 0.0], [0.0, 5.0, 0.0]]
    live = {}
    for _ in range(60):
        j = int(rng.integers(4))
        scene = Scene(obstacles=tuple(Box((float(rng.uniform(10, 30)), float(rng.uniform(-9, 9))), (1.0, 1.0)) for _ in range(int(rng.integers(0, 4)))))
        live[j] = World(scene, P, shared=shared, slot=j)
        live[j].reset(start)
        k = max(live) + 1
        if all(i in live for i in range(k)):
            shared.move(np.stack([live[i].pose for i in range(k)]), np.zeros((k, 2)), np.zeros((k, 2)))
    assert len(shared.space.static_body.shapes) == 0
    # the batched velocity update wrote a record for every body: static ones at rest, none read past the buffer
    assert all(tuple(b.velocity) == (0.0, 0.0) and b.angular_velocity == 0.0 for b in shared.space.bodies if b.body_type == pymunk.Body.STATIC)
    with pytest.raises(ValueError, match="slots"):
        shared.move(np.zeros((1, 2, 3)), np.zeros((1, 2)), np.zeros((1, 2)))  # slots 0 .. 3 live: all move together
    with pytest.raises(ValueError, match="slot 0"):
        World(Scene(), P, slot=3)  # a world of its own has no slot to choose
    assert len(shared.space.shapes) == sum(len(w.scene.obstacles) + 2 for w in live.values())
    assert len(shared.space.bodies) == 2 * len(live) + len(live)  # vehicles, and each world's static body
