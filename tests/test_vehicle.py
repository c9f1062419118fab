"""Eq. (1): exact arc integration, vectorisation, clipping, actuator limits, parameter validation."""

import math

import numpy as np
import pytest

from fleet_env import vehicle as vm

P = vm.VehicleParams(actuator=vm.ActuatorLimits(None, None))  # eq. (1) as printed: no actuator limits


def test_defaults_are_the_vipalab_numbers():
    assert P.wheelbase == 1.63 and P.v_max == 2.5 and P.r_c_min == 2.83
    assert (P.length, P.width) == (1.96, 1.30)
    assert math.degrees(P.gamma_max) == pytest.approx(29.94, abs=0.01)
    assert P.enclosing_radius == pytest.approx(0.5 * math.hypot(1.96, 1.30))
    assert P.kappa_max == pytest.approx(1 / 2.83)
    assert not P.actuator.active
    assert vm.VehicleParams().actuator == vm.ActuatorLimits(3.0, 1.0)


def test_straight_line_closed_form():
    pose = np.array([[1.0, -2.0, 0.7]])
    for _ in range(37):
        pose, v, g = vm.step(pose, [0.0], [0.0], [2.0], [0.0], P, 0.1)
    d = 37 * 0.2
    np.testing.assert_allclose(pose[0], [1 + d * math.cos(0.7), -2 + d * math.sin(0.7), 0.7], atol=1e-12)


@pytest.mark.parametrize("gamma", [0.3, -0.45, 1e-9, P.gamma_max])
def test_circle_closed_form(gamma):
    """Constant gamma: the reference point runs on a circle of radius l_b / tan(gamma) about a fixed centre."""
    r = P.wheelbase / math.tan(gamma)
    x0, y0, th0 = 3.0, 4.0, -1.1
    centre = np.array([x0 - r * math.sin(th0), y0 + r * math.cos(th0)])
    pose = np.array([[x0, y0, th0]])
    v, dt, n = 1.7, 0.1, 250
    for _ in range(n):
        pose, *_ = vm.step(pose, [0.0], [0.0], [v], [gamma], P, dt)
    phi = v * n * dt / r  # swept angle
    expected = [centre[0] + r * math.sin(th0 + phi), centre[1] - r * math.cos(th0 + phi)]
    np.testing.assert_allclose(pose[0, :2], expected, rtol=0, atol=1e-9 * max(1.0, abs(r)))
    assert float(vm.wrap_angle(pose[0, 2] - (th0 + phi))) == pytest.approx(0.0, abs=1e-9)
    if abs(r) < 1e3:
        assert np.linalg.norm(pose[0, :2] - centre) == pytest.approx(abs(r), abs=1e-9)


def test_arc_matches_fine_euler_integration():
    """The exact step is the limit of Euler integration of eq. (1) with a vanishing step."""
    x, y, th = 0.0, 0.0, 0.3
    v, gamma, T = 2.0, 0.4, 0.1
    kappa = math.tan(gamma) / P.wheelbase
    n = 200_000
    h = T / n
    for _ in range(n):
        x, y, th = x + h * v * math.cos(th), y + h * v * math.sin(th), th + h * v * kappa
    ex = vm.arc_pose(0.0, 0.0, 0.3, kappa, v * T)
    np.testing.assert_allclose([ex[0], ex[1], ex[2]], [x, y, th], atol=1e-6)


def test_vectorised_equals_one_at_a_time(rng):
    """50 vehicles stepped together move as each does alone."""
    n = 50
    pose = np.column_stack([rng.uniform(-50, 50, (n, 2)), rng.uniform(-math.pi, math.pi, n)])
    v_cmd = rng.uniform(-1, 4, n)
    g_cmd = rng.uniform(-1, 1, n)
    v_cmd[3] = 0.0
    g_cmd[4] = 0.0
    batch, vb, gb = vm.step(pose, np.zeros(n), np.zeros(n), v_cmd, g_cmd, P)
    for i in range(n):
        one, v1, g1 = vm.step(pose[i : i + 1], [0.0], [0.0], [v_cmd[i]], [g_cmd[i]], P)
        np.testing.assert_array_equal(one[0], batch[i])
        assert (v1[0], g1[0]) == (vb[i], gb[i])


def test_commands_are_clipped():
    pose = np.zeros((3, 3))
    _, v, g = vm.step(pose, np.zeros(3), np.zeros(3), [-1.0, 9.0, 1.0], [2.0, -2.0, 0.1], P)
    np.testing.assert_allclose(v, [0.0, P.v_max, 1.0])
    np.testing.assert_allclose(g, [P.gamma_max, -P.gamma_max, 0.1])


def test_zero_speed_does_not_move():
    pose = np.array([[1.0, 2.0, 0.5]])
    new, *_ = vm.step(pose, [0.0], [0.0], [0.0], [0.5], P)
    np.testing.assert_allclose(new, pose)


def test_actuator_limits_on_by_default_and_bound_the_rates():
    limited = vm.VehicleParams(actuator=vm.ActuatorLimits(max_accel=1.0, max_steer_rate=0.5))
    pose = np.zeros((1, 3))
    _, v, g = vm.step(pose, [0.0], [0.0], [2.5], [0.5], P, 0.1)
    assert (v[0], g[0]) == (2.5, 0.5)  # the paper's model: commands apply at once
    _, v, g = vm.step(pose, [0.0], [0.0], [2.5], [0.5], vm.VehicleParams(), 0.1)
    assert v[0] == pytest.approx(0.3) and g[0] == pytest.approx(0.1)  # defaults: 3 m/s^2, 1 rad/s
    for n in (1, 12):  # the float path (n <= 8) and the array path clip alike
        _, v, g = vm.step(np.zeros((n, 3)), [1.0] * n, [0.1] * n, [2.5] * n, [0.5] * n, limited, 0.1)
        np.testing.assert_allclose(v, 1.1)
        np.testing.assert_allclose(g, 0.15)
    _, v, g = vm.step(pose, [1.0], [0.1], [2.5], [0.5], limited, 0.1)
    assert v[0] == pytest.approx(1.1) and g[0] == pytest.approx(0.15)
    _, v, g = vm.step(pose, [1.0], [0.1], [0.0], [-0.5], limited, 0.1)
    assert v[0] == pytest.approx(0.9) and g[0] == pytest.approx(0.05)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"wheelbase": -1.63}, "wheelbase"),
        ({"wheelbase": float("nan")}, "wheelbase"),
        ({"v_max": 0.0}, "v_max"),
        ({"r_c_min": -2.0}, "r_c_min"),
        ({"width": 0.0}, "width"),
        ({"rear_overhang": 5.0}, "rear_overhang"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        vm.VehicleParams(**kwargs)


def test_bad_actuator_limits():
    with pytest.raises(ValueError, match="max_accel"):
        vm.ActuatorLimits(max_accel=-1.0)


def test_footprint_geometry():
    pose = np.array([[0.0, 0.0, math.pi / 2]])
    corners = vm.footprints(pose, P)[0]
    # heading north: the box spans x in +/- width/2, y from -overhang to length - overhang
    np.testing.assert_allclose(np.sort(corners[:, 0]), [-0.65, -0.65, 0.65, 0.65], atol=1e-12)
    np.testing.assert_allclose(np.sort(corners[:, 1]), [-0.165, -0.165, 1.795, 1.795], atol=1e-12)
    np.testing.assert_allclose(vm.footprint_centres(pose, P)[0], [0.0, 0.815], atol=1e-12)
