"""Controllers: Lyapunov target reaching (SPEC 5), limit cycles and enclosing ellipses (SPEC 6)."""

import math

import numpy as np
import pytest

from fleet_env import vehicle as vm
from fleet_env.control import ellipses as el
from fleet_env.control import limit_cycle as lc
from fleet_env.control.lyapunov import (
    LyapunovGains,
    curvature_command,
    errors_from_frame,
    lyapunov_control,
    lyapunov_derivative,
    lyapunov_value,
    tracking_errors,
)
from fleet_env.world import Box, Circle, Polygon, Scene, World

P = vm.VehicleParams()
G = LyapunovGains()


def _random_states(rng, n, v_T):
    pose = np.column_stack([rng.uniform(-5, 5, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    tgt = pose.copy()
    tgt[:, :2] += rng.uniform(-4, 4, (n, 2))
    tgt[:, 2] = pose[:, 2] + rng.uniform(-1.3, 1.3, n)  # |e_theta| < pi/2, as the law assumes
    return pose, tgt, np.full(n, v_T) if np.isscalar(v_T) else v_T


def _fd_lyapunov_rate(pose, tgt, v_T, omega_T, gains, h=1e-6):
    """dV/dt by central differences along the closed-loop flow (unclipped commands, curvature c_c)."""
    err = tracking_errors(pose, tgt)
    c_c, v_b = curvature_command(err, v_T, omega_T, gains)
    v = v_T * np.cos(err.e_theta) + v_b

    def flow(s):
        p, t = pose.copy(), tgt.copy()
        p[:, 0] += s * v * np.cos(pose[:, 2])
        p[:, 1] += s * v * np.sin(pose[:, 2])
        p[:, 2] += s * v * c_c
        t[:, 0] += s * v_T * np.cos(tgt[:, 2])
        t[:, 1] += s * v_T * np.sin(tgt[:, 2])
        t[:, 2] += s * omega_T
        return lyapunov_value(tracking_errors(p, t), gains)

    return (flow(h) - flow(-h)) / (2 * h), lyapunov_derivative(err, v_T, omega_T, gains)


@pytest.mark.parametrize("gains", [G, LyapunovGains(0.1, 0.6, 10, 0.1, 0.3, 0.01)])
@pytest.mark.parametrize("kind", ["static", "straight"])
def test_lyapunov_derivative_is_non_positive(gains, kind):
    rng = np.random.default_rng(0)
    n = 3000
    v_T = 0.0 if kind == "static" else rng.uniform(0.1, 2.0, n)
    pose, tgt, v_T = _random_states(rng, n, v_T)
    fd, closed = _fd_lyapunov_rate(pose, tgt, v_T, np.zeros(n), gains)
    np.testing.assert_allclose(fd, closed, atol=1e-6)  # the SPEC's V' formula
    assert np.all(fd <= 1e-9)
    assert np.mean(fd < -1e-6) > 0.99  # and it is not zero everywhere


def test_curved_targets_can_raise_V_only_through_the_omega_term():
    rng = np.random.default_rng(1)
    n = 2000
    pose, tgt, v_T = _random_states(rng, n, rng.uniform(0.1, 2.0, n))
    omega = rng.uniform(-0.5, 0.5, n)
    fd, closed = _fd_lyapunov_rate(pose, tgt, v_T, omega, G)
    np.testing.assert_allclose(fd, closed, atol=1e-6)
    err = tracking_errors(pose, tgt)
    bound = G.K_l * omega * err.d**2 * np.sin(err.e_RT) * np.cos(err.e_RT)
    assert np.all(fd <= np.maximum(bound, 0) + 1e-9)


def test_errors_from_the_vehicle_frame_match_world_errors():
    rng = np.random.default_rng(2)
    pose, tgt, _ = _random_states(rng, 50, 1.0)
    a = tracking_errors(pose, tgt)
    b = errors_from_frame(a.e_x, a.e_y, a.e_theta)
    np.testing.assert_allclose(b.e_RT, a.e_RT, atol=1e-12)
    np.testing.assert_allclose(b.d, a.d, atol=1e-12)


def _track(kappa_of_t, seconds=40.0):
    tgt = np.array([[0.0, 0.0, 0.0]])
    veh = np.array([[-1.3, 0.0, 0.0]])
    v, g = np.zeros(1), np.zeros(1)
    errors = []
    for k in range(int(seconds / 0.1)):
        t = 0.1 * k
        v_T, w_T = 1.2, 1.2 * kappa_of_t(t)
        vc, gc = lyapunov_control(tracking_errors(veh, tgt), [v_T], [w_T], G, P)
        assert 0 <= vc[0] <= P.v_max and abs(gc[0]) <= P.gamma_max
        veh, v, g = vm.step(veh, v, g, vc, gc, P, 0.1)
        x, y, th = vm.arc_pose(tgt[:, 0], tgt[:, 1], tgt[:, 2], kappa_of_t(t), v_T * 0.1)
        tgt = np.stack([x, y, th], axis=1)
        errors.append(float(np.hypot(*(tgt[0, :2] - veh[0, :2]))))
    return np.array(errors)


@pytest.mark.parametrize(
    "name, kappa",
    [("straight", lambda t: 0.0), ("circle r = 6 m", lambda t: 1 / 6.0), ("S-curve", lambda t: 0.15 * math.sin(0.3 * t))],
)
def test_converges_to_a_moving_target(name, kappa):
    """SPEC 5's check: a target at 1.2 m/s from 1.3 m behind; after 20 s the error is centimetric.

    Measured with the defaults: mean 0.000004 / 0.001 / 0.003 m, max 0.00004 / 0.006 / 0.011 m.
    """
    e = _track(kappa)
    assert e[0] > 1.0
    assert e[200:].mean() < 0.01
    assert e[200:].max() < 0.03


def test_limit_cycle_field_converges_onto_the_ellipse():
    A, B, mu = 3.0, 1.5, 1.0
    for m in (1, -1):
        for start in [(0.2, 0.1), (6.0, -4.0), (-1.0, 2.5), (0.0, -0.5)]:
            x, y = start
            h = 1e-3
            for _ in range(20_000):  # RK2 on the field for 20 s
                fx, fy = lc.cycle_field(x, y, A, B, m, mu)
                mx, my = x + 0.5 * h * fx, y + 0.5 * h * fy
                fx, fy = lc.cycle_field(mx, my, A, B, m, mu)
                x, y = x + h * fx, y + h * fy
            assert x**2 / A**2 + y**2 / B**2 == pytest.approx(1.0, abs=1e-4)


def test_rho_dynamics_closed_form():
    """d rho / dt = 2 mu rho (1 - rho) along the field (SPEC 6)."""
    rng = np.random.default_rng(3)
    A, B, mu = 2.5, 1.2, 0.7
    xs, ys = rng.uniform(-5, 5, 100), rng.uniform(-5, 5, 100)
    fx, fy = lc.cycle_field(xs, ys, A, B, 1, mu)
    rho = xs**2 / A**2 + ys**2 / B**2
    drho = 2 * xs * fx / A**2 + 2 * ys * fy / B**2
    np.testing.assert_allclose(drho, 2 * mu * rho * (1 - rho), rtol=1e-12, atol=1e-12)


def test_direction_rule_and_passing():
    e = (0.0, 0.0, 2.0, 1.0, 0.0)
    target = (10.0, 0.0)
    assert lc.direction(e, (-5.0, 1.0), target) == 1  # left of the obstacle -> target axis: clockwise
    assert lc.direction(e, (-5.0, -1.0), target) == -1
    assert not lc.passed(e, (-1.0, 3.0), target) and lc.passed(e, (1.0, 3.0), target)
    assert lc.segment_hits(np.array([e]), (-5.0, 0.5), target)[0]
    assert not lc.segment_hits(np.array([e]), (-5.0, 3.0), (10.0, 3.0))[0]


def test_vehicle_passes_an_obstacle_without_contact():
    """Static goal behind a box: hierarchical selection around it, no contact, goal reached."""
    for lateral in (0.3, -0.3):
        box = Box((10.0, lateral), (2.0, 2.0), 0.4)
        world = World(Scene(obstacles=(box,)), P)
        world.reset([[0.0, 0.0, 0.0]])
        cfg = lc.LimitCycleConfig()
        ellipse = el.inflate(el.scene_ellipses(world.scene), P.enclosing_radius + cfg.margin)
        selector = lc.AvoidanceSelector(cfg)
        goal = np.array([[22.0, 0.0, 0.0]])
        avoided, rhos = False, []
        for _ in range(400):
            pose = world.pose[0]
            avoid, around, m = selector.select(ellipse[None], pose[None], goal[:, :2])
            vc, gc = lyapunov_control(tracking_errors(world.pose, goal), [1.0], [0.0], G, P)
            v, g = float(vc[0]), float(gc[0])
            if avoid[0]:
                avoided = True
                v, g = lc.avoidance_command(around[0], pose, 1.5, m[0], cfg, P)
                rhos.append(lc.rho_of(ellipse[0], pose[0], pose[1]))
            result = world.step([v], [g])
            assert not result.contacts
            if np.hypot(*(world.pose[0, :2] - goal[0, :2])) < 0.5:
                break
        assert avoided
        assert np.hypot(*(world.pose[0, :2] - goal[0, :2])) < 0.5
        assert min(rhos) >= 0.9


def test_box_and_circle_ellipses_contain_their_shapes():
    ex = el.obstacle_ellipse(Box((1.0, 2.0), (4.0, 2.0), 0.3))
    assert ex[2] == pytest.approx(4 / math.sqrt(2)) and ex[3] == pytest.approx(2 / math.sqrt(2))
    for corner in Box((1.0, 2.0), (4.0, 2.0), 0.3).vertices():
        assert lc.rho_of(ex, *corner) == pytest.approx(1.0)
    tall = el.obstacle_ellipse(Box((0.0, 0.0), (1.0, 3.0)))
    assert tall[2] > tall[3] and abs(abs(tall[4]) - math.pi / 2) < 1e-9
    assert el.obstacle_ellipse(Circle((3.0, 4.0), 1.5)) == (3.0, 4.0, 1.5, 1.5, 0.0)
    poly = Polygon(((0, 0), (4, 0), (5, 1), (1, 2)))
    pe = el.obstacle_ellipse(poly)
    assert all(lc.rho_of(pe, *v) <= 1 + 1e-9 for v in poly.vertices)


def test_inflated_ellipse_contains_the_margin():
    e = np.array([(0.0, 0.0, 3.0, 1.0, 0.5)])
    big = el.inflate(e, 1.2)[0]
    t = np.linspace(0, 2 * math.pi, 400)
    # boundary points of the original, pushed out by 1.2 m along the normal, stay inside the inflated one
    x, y = 3 * np.cos(t), np.sin(t)
    nx, ny = np.cos(t) / 3, np.sin(t)
    nrm = np.hypot(nx, ny)
    px, py = x + 1.2 * nx / nrm, y + 1.2 * ny / nrm
    c, s = math.cos(0.5), math.sin(0.5)
    wx, wy = c * px - s * py, s * px + c * py
    assert max(lc.rho_of(big, a, b) for a, b in zip(wx, wy)) <= 1 + 1e-9


def test_scan_ellipses_contain_the_points_and_sit_on_the_obstacles():
    from fleet_env.sensors import Lidar, LidarConfig

    scene = Scene(obstacles=(Box((6.0, 1.0), (2.0, 2.0)), Circle((-5.0, -4.0), 1.0)))
    world = World(scene, P)
    world.reset([[0.0, 0.0, 0.0]])
    lidar = Lidar(LidarConfig(n_beams=180, max_range=12.0))
    ranges = lidar.scan(world.pose, P, world.geometry)[0]
    found = el.ellipses_from_scan(ranges, lidar.bearings, 12.0)
    assert len(found) == 2
    pts, _ = el.scan_points(ranges, lidar.bearings, 12.0)
    centre = vm.footprint_centres(world.pose, P)[0]
    for p in pts:  # every hit point is inside some fitted ellipse
        assert min(lc.rho_of(e, *p) for e in found) <= 1 + 1e-9
    true = np.array([[6.0, 1.0], [-5.0, -4.0]]) - centre
    for e in found:
        assert np.min(np.hypot(*(true - e[:2]).T)) < 1.5


def test_the_selector_on_many_vehicles_equals_one_selector_each():
    """One AvoidanceSelector over 40 vehicles (each its own obstacles, NaN-padded to the most, some none;
    some with a path ahead) chooses, step after step, exactly what 40 selectors of one vehicle choose."""
    rng = np.random.default_rng(5)
    n, M, P_ = 40, 5, 3
    cfg = lc.LimitCycleConfig()
    counts = rng.integers(0, M + 1, n)
    ell = np.full((n, M, 5), np.nan)
    for r in range(n):
        c = counts[r]
        ell[r, :c] = np.column_stack([rng.uniform(2, 12, c), rng.uniform(-3, 3, c), rng.uniform(1, 2.5, c), rng.uniform(0.5, 1, c), rng.uniform(-1, 1, c)])
    many, ones = lc.AvoidanceSelector(cfg, n), [lc.AvoidanceSelector(cfg) for _ in range(n)]
    pose = np.column_stack([np.zeros(n), rng.uniform(-1, 1, n), np.zeros(n)])
    seen = set()
    for step in range(60):
        target = pose[:, :2] + [3.0, 0.0]
        path = target[:, None] + np.arange(1, P_ + 1)[None, :, None] * [1.5, 0.0]
        got = many.select(ell, pose, target, path)
        for r in range(n):
            one = ones[r].select(ell[r : r + 1, : counts[r]], pose[r : r + 1], target[r : r + 1], path[r : r + 1])
            assert got[0][r] == one[0][0] and got[2][r] == one[2][0]
            if one[0][0]:
                np.testing.assert_array_equal(got[1][r], one[1][0])
                seen.add(r)
        pose[:, 0] += 0.25
        pose[:, 1] += np.where(got[0], 0.1 * got[2], 0.0)  # sidestep while avoiding: a release follows
    assert len(seen) > 10  # most vehicles with obstacles avoided one


def test_the_selector_says_when_an_avoidance_starts_again_round_the_same_obstacle():
    """A line passing 1 m from the centre of a 1.1 m circle meets it, but not the circle shrunk for the
    release test: avoidance starts, is kept for ``release_steps`` - 1 steps, then starts again round the
    same obstacle (``started`` says so each time; a caller's m would otherwise be lost)."""
    cfg = lc.LimitCycleConfig()
    sel = lc.AvoidanceSelector(cfg, 1)
    ell, pose, target = np.array([[[5.0, 1.0, 1.1, 1.1, 0.0]]]), np.zeros((1, 3)), np.array([[10.0, 0.0]])
    started = []
    for _ in range(2 * cfg.release_steps):
        avoid, _, _ = sel.select(ell, pose, target)
        assert avoid[0] and sel.active[0] == 0
        started.append(bool(sel.started[0]))
    assert started == ([True] + [False] * (cfg.release_steps - 1)) * 2
    sel.reset()
    assert not sel.started[0]


def test_heading_setpoint_rate_is_the_setpoints_change_along_the_motion():
    """theta_c' (SPEC 6: the field's Jacobian times the vehicle's velocity) against a central difference of
    theta_c along the vehicle's straight motion, at points inside, on and outside the cycle."""
    e = np.array([1.0, -2.0, 3.0, 1.5, 0.4])
    for x, y, th, m in [(4.0, 1.0, 0.3, 1), (1.0, -0.5, 2.0, -1), (-3.0, -4.0, -1.0, 1), (3.5, -1.0, 1.2, -1)]:
        v, h = 1.3, 1e-5
        _, rate = lc.heading_setpoint(e, np.array([x, y, th]), v, m, 1.0)
        ahead = lc.heading_setpoint(e, np.array([x + v * h * np.cos(th), y + v * h * np.sin(th), th]), v, m, 1.0)[0]
        behind = lc.heading_setpoint(e, np.array([x - v * h * np.cos(th), y - v * h * np.sin(th), th]), v, m, 1.0)[0]
        assert float(rate) == pytest.approx(float(np.angle(np.exp(1j * (ahead - behind)))) / (2 * h), rel=1e-5, abs=1e-7)


def test_path_offset_is_where_the_path_passes_across_the_centre_to_its_end():
    e = np.array([[2.0, 1.0, 1.0, 1.0, 0.0]])
    straight = np.array([[[0.0, 0.0], [4.0, 0.0], [10.0, 0.0]]])  # passes 1 m right of the centre, heading +x
    # its closest point (2, 0), across the line centre -> (10, 0): -cos(atan2(-1, 8)) = -8 / sqrt(65)
    assert lc.path_offset(e, straight)[0] == pytest.approx(-8.0 / math.hypot(8.0, 1.0), abs=1e-12)
    assert lc.path_direction(e, straight)[0] == -1
    bent = np.array([[[0.0, 0.0], [2.0, 3.5], [6.0, 3.5]]])  # by (2, 3.5): 2.5 m to the left
    assert lc.path_offset(e, bent)[0] > 0 and lc.path_direction(e, bent)[0] == 1


def test_path_direction_needs_a_path_of_two_points():
    with pytest.raises(ValueError, match="at least 2 points"):
        lc.path_direction(np.array([[0.0, 0.0, 2.0, 1.0, 0.0]]), np.array([[[1.0, 1.0]]]))


def test_the_law_asks_a_car_past_its_resting_target_to_back_up_and_below_zero_keeps_it():
    # a target at rest 1 m behind, same heading: e_x = -1, e_y = 0, e_theta = 0, so SPEC 5's
    # v = v_T cos(e_theta) + K_x (K_d e_x + ...) = -K_x K_d; a forward-only car stops (v = 0)
    err = errors_from_frame(np.array([-1.0]), np.array([0.0]), np.array([0.0]))
    v, _ = lyapunov_control(err, [0.0], [0.0], G, P)
    v_kept, _ = lyapunov_control(err, [0.0], [0.0], G, P, below_zero=True)
    assert v[0] == 0.0
    assert v_kept[0] == pytest.approx(-G.K_x * G.K_d)
