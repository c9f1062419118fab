"""Leader limits, eq. (21)-(30): the corrected speed bound and r_cL_min keep every target attainable."""

import math

import numpy as np
import pytest

from fleet_env import formation as fm
from fleet_env import vehicle as vm

P = vm.VehicleParams()
V_MAX, RC = P.v_max, P.r_c_min


def test_closed_forms_for_the_paper_formations():
    lim = fm.leader_limits([fm.PAPER_TRIANGLE, fm.PAPER_LINE], V_MAX, RC)
    assert lim.l_m == 3.0
    assert lim.r_c_min == pytest.approx(5.83)  # eq. (30)
    assert lim.v_max == pytest.approx(2.5 / (1 + 3 / 2.83))  # corrected eq. (29)
    assert lim.v_max_tight == pytest.approx(2.5 * 5.83 / 8.83)
    assert lim.v_max_paper == math.inf  # printed eq. (29) breaks down for l_m >= r_c_min
    line = fm.leader_limits(fm.PAPER_LINE, V_MAX, RC)
    assert (line.v_max, line.r_c_min, line.v_max_paper) == (V_MAX, RC, V_MAX)
    small = fm.leader_limits([[-5.0, 1.0]], V_MAX, RC)
    assert small.v_max_paper == pytest.approx(2.5 / (1 - 1 / 2.83))


def _drive_circle(F, v_L, radius, direction, seconds=30.0, dt=0.1):
    """Leader on a circle at v_L; returns every target's speed and |v_T / omega_T| along the way."""
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=0.5, keep=50.0)
    kappa = direction / radius
    # lay the history on the circle first so that every target is on it too
    for _ in range(int(30.0 / (v_L * dt)) + 1):
        buf.extend(kappa, v_L * dt)
    speeds, radii = [], []
    for _ in range(int(seconds / dt)):
        buf.extend(kappa, v_L * dt)
        t = fm.virtual_targets(buf, v_L, F)
        speeds.append(np.abs(t.v))
        radii.append(np.abs(t.v / t.omega))
    return np.array(speeds), np.array(radii)


@pytest.mark.parametrize("F", [fm.PAPER_TRIANGLE, fm.triangle(4, 4.0, 2.0), fm.echelon(3, 4.0, 1.5), fm.diamond(5)])
@pytest.mark.parametrize("direction", [1, -1])
def test_targets_stay_attainable_at_the_bound(F, direction):
    lim = fm.leader_limits(F, V_MAX, RC)
    for v_L in (lim.v_max, lim.v_max_tight):
        speeds, radii = _drive_circle(F, v_L, lim.r_c_min, direction)
        assert speeds.max() <= V_MAX + 1e-9
        assert radii.min() >= RC - 1e-9
    # the tight bound is tight when a target sits at l_m on the outside of the turn: it runs at v_max
    speeds, _ = _drive_circle(F, lim.v_max_tight, lim.r_c_min, direction)
    if np.any(-direction * F[:, 1] == lim.l_m):
        assert speeds.max() == pytest.approx(V_MAX, abs=1e-9)
    else:
        assert speeds.max() < V_MAX


def test_printed_eq29_lets_the_outer_target_exceed_v_max():
    F = np.array([[-5.0, -1.0], [-5.0, 1.0]])
    lim = fm.leader_limits(F, V_MAX, RC)
    speeds, _ = _drive_circle(F, lim.v_max_paper, lim.r_c_min, 1)
    assert speeds.max() > V_MAX * 1.2


def test_tighter_turn_than_r_cL_min_breaks_the_radius_constraint():
    lim = fm.leader_limits(fm.PAPER_TRIANGLE, V_MAX, RC)
    _, radii = _drive_circle(fm.PAPER_TRIANGLE, 1.0, lim.r_c_min * 0.9, 1)
    assert radii.min() < RC


def test_curvature_aware_speed_bound():
    F = fm.PAPER_TRIANGLE
    assert fm.leader_speed_bound(F, 0.0, V_MAX) == V_MAX
    kappa = 1 / 8.0
    v = fm.leader_speed_bound(F, kappa, V_MAX)
    assert v == pytest.approx(V_MAX / (1 + 3 * kappa))
    # with rates: the target moving faster along the path or sideways lowers the bound
    rate = np.array([[0.5, 0.0], [0.0, 1.0]])
    vr = fm.leader_speed_bound(F, kappa, V_MAX, rate)
    assert vr == pytest.approx(min(V_MAX / (1 + 3 * kappa) - 0.5, np.sqrt(V_MAX**2 - 1.0) / (1 - 3 * kappa)))
    # at that speed every target's full velocity is within v_max
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=1.0, keep=40.0)
    for _ in range(400):
        buf.extend(kappa, 0.1)
    t = fm.virtual_targets(buf, vr, F, rate)
    assert np.linalg.norm(t.velocity, axis=1).max() == pytest.approx(V_MAX, abs=1e-9)


def test_curvature_bounds_per_side():
    left, right = fm.leader_curvature_bound(fm.echelon(2, 5.0, 2.0, side="left"), RC)
    assert left == pytest.approx(1 / (RC + 4.0)) and right == pytest.approx(1 / RC)


def test_bad_arguments():
    with pytest.raises(ValueError, match="v_max"):
        fm.leader_limits(fm.PAPER_TRIANGLE, -1.0, RC)
    with pytest.raises(ValueError, match="r_c_min"):
        fm.leader_limits(fm.PAPER_TRIANGLE, V_MAX, 0.0)
    with pytest.raises(ValueError, match=r"formation\[1\] has a non-finite"):
        fm.leader_limits([fm.PAPER_TRIANGLE, [[-5.0, np.nan]]], V_MAX, RC)
    with pytest.raises(ValueError, match="formation_rate"):
        fm.leader_speed_bound(fm.PAPER_TRIANGLE, 0.1, V_MAX, np.zeros((3, 2)))
