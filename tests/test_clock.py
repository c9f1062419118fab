"""The SFR's clock per metre of the leader's travel (fleet_env.formation.clock): the exact curvature of a
target's path while the formation changes (eq. (22) with eq. (2)-(4) and (7)), and a clock that keeps it
within 1 / (steering_margin r_c_min) at any leader speed."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from fleet_env import formation as fm
from fleet_env.formation.clock import FORWARD, RATE_FRACTION, TimeScale, schedule, step_scales, target_curvature
from fleet_env.scenarios.paper import PaperSpec

SC = PaperSpec().build()
A, TRIANGLE, LINE = fm.PAPER_A, SC.formations["triangle"], SC.formations["line"]
LIMIT = 1.0 / (SC.steering_margin * SC.vehicle.r_c_min)


@pytest.mark.parametrize("kappa0", [0.0, 0.08, -0.12])
def test_target_curvature_is_the_curvature_of_the_path_the_target_traces(kappa0):
    """A leader on a circle of curvature kappa0 (or a line); the SFR's clock tau(s) = lam0 s + lam1 s^2 / 2
    per metre s of the leader's travel, E(tau) = expm(A tau) E0 (eq. (7)); each target at arc length
    s + h_i, offset l_i (eq. (2)). The formula's curvature equals the traced path's, by finite differences."""
    lam0, lam1 = 0.6, 0.05
    E0 = LINE - TRIANGLE

    def positions(s):
        tau = lam0 * s + 0.5 * lam1 * s * s
        F = LINE - expm(A * tau) @ E0
        station = s + F[:, 0]
        if kappa0 == 0.0:
            x, y, th = station, np.zeros_like(station), np.zeros_like(station)
        else:
            th = kappa0 * station
            x, y = np.sin(th) / kappa0, (1.0 - np.cos(th)) / kappa0
        return np.stack([x - F[:, 1] * np.sin(th), y + F[:, 1] * np.cos(th)], axis=-1), F, tau

    d = 1e-3
    for s in (0.5, 3.0, 9.0):
        (p0, _, _), (p1, F, tau), (p2, _, _) = positions(s - d), positions(s), positions(s + d)
        v, a = (p2 - p0) / (2 * d), (p2 - 2 * p1 + p0) / (d * d)
        traced = (v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / np.hypot(v[:, 0], v[:, 1]) ** 3
        E = expm(A * tau) @ E0
        rate = -A @ E  # f_tau
        got = target_curvature(lam0 + lam1 * s, lam1, rate, A @ rate, F[:, 1], np.full(2, kappa0), np.zeros(2))
        np.testing.assert_allclose(got, traced, rtol=1e-5, atol=1e-6)


def test_a_constant_formation_turns_at_eq_3_4s_curvature():
    """lam = 0: kappa_T = kappa / (1 - l kappa), eq. (3)-(4)'s omega_T / v_T."""
    l, kappa = np.array([-2.0, 1.5]), np.array([0.2, 0.2])
    got = target_curvature(0.0, 0.0, np.ones((2, 2)), np.ones((2, 2)), l, kappa, np.zeros(2))
    np.testing.assert_allclose(got, kappa / (1.0 - l * kappa))


@pytest.mark.parametrize("v_leader", [0.3, 1.0, 2.0])
def test_the_clock_keeps_every_target_attainable_at_any_leader_speed(v_leader):
    """Triangle -> line from rest on a straight path: the targets as the env computes them (eq. (2)-(4)
    with f' and f'') turn at most 1 / (steering_margin r_c_min) (+ 2 %: the step's discretisation),
    slide forward at least FORWARD v_L, every rate stays within max_rate, sigma starts at 0 and the change
    completes."""
    sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, tol=SC.sfr_tolerance, speed=0.0), TimeScale(SC.max_rate, LIMIT)
    sigmas, bent, rates = [], [], []
    while not sfr.done and sfr.elapsed < 600.0:
        sfr.set_speed(*clock.step(SC.dt, sfr, v_leader))
        v, omega, _ = fm.target_velocities(v_leader, 0.0, sfr.formation, sfr.rate, sfr.acceleration)
        sigmas.append(sfr.speed)
        bent.append(np.abs(omega / v).max())
        rates.append(sfr.rate.copy())
        sfr.step(SC.dt)
    rates = np.array(rates)
    assert sfr.done and sigmas[0] < 0.05 * max(sigmas)
    assert max(bent) <= 1.02 * LIMIT
    if v_leader < 0.5:  # slow: the curvature is of the bound's order (the bound is what sets the pace)
        assert max(bent) > 0.4 * LIMIT
    assert np.abs(rates).max() <= SC.max_rate + 1e-12
    assert (1.0 + rates[:, :, 0] / v_leader).min() >= FORWARD - 1e-9


def test_at_cruise_the_rates_reach_their_share_of_max_rate():
    """At 2 m/s the curvature bound leaves the time goal in charge for a while: the fastest rate gets within
    reach of RATE_FRACTION max_rate (not far below it, not above it by more than the filter's overshoot)."""
    sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, tol=SC.sfr_tolerance, speed=0.0), TimeScale(SC.max_rate, LIMIT)
    peak = 0.0
    while not sfr.done:
        sfr.set_speed(*clock.step(SC.dt, sfr, 2.0))
        peak = max(peak, float(np.abs(sfr.rate).max()))
        sfr.step(SC.dt)
    assert 0.5 * RATE_FRACTION * SC.max_rate < peak <= 1.05 * RATE_FRACTION * SC.max_rate


def test_a_stopped_leader_stops_the_clock():
    sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, speed=0.0), TimeScale(SC.max_rate, LIMIT)
    for _ in range(50):
        sfr.set_speed(*clock.step(SC.dt, sfr, 1.0))
        sfr.step(SC.dt)
    F = sfr.formation.copy()
    for _ in range(20):
        assert clock.step(SC.dt, sfr, 0.0) == (0.0, 0.0)
        sfr.set_speed(clock.sigma, clock.rate)
        sfr.step(SC.dt)
    np.testing.assert_array_equal(sfr.formation, F)


def test_on_a_turn_at_the_leaders_limit_the_targets_stay_within_the_bound():
    """A reconfiguration under way when the leader starts a turn on which the inner target of the
    constant formation would turn exactly at the bound: the clock slows the change (the goal drops to 0)
    so that no target turns tighter than the bound (+ 2 %), and the change completes after the turn."""
    sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, tol=SC.sfr_tolerance, speed=0.0), TimeScale(SC.max_rate, LIMIT)
    for _ in range(60):
        sfr.set_speed(*clock.step(SC.dt, sfr, 1.0))
        sfr.step(SC.dt)
    kappa = 1.0 / (1.0 / LIMIT + sfr.formation[:, 1].max())  # the inner (left) target on the bound
    bent = []
    for _ in range(100):
        sfr.set_speed(*clock.step(SC.dt, sfr, 1.0, np.full(2, kappa), np.zeros(2)))
        v, omega, _ = fm.target_velocities(1.0, kappa, sfr.formation, sfr.rate, sfr.acceleration)
        bent.append(np.abs(omega / v).max())
        sfr.step(SC.dt)
    assert max(bent) <= 1.02 * LIMIT
    while not sfr.done and sfr.elapsed < 300.0:
        sfr.set_speed(*clock.step(SC.dt, sfr, 1.0))
        sfr.step(SC.dt)
    assert sfr.done


def test_step_scales_batched_is_each_one_alone_bit_for_bit():
    rng = np.random.default_rng(3)
    k = 40
    sfrs = [fm.Reconfiguration(A, TRIANGLE + rng.normal(scale=0.5, size=(2, 2)), LINE, speed=0.0) for _ in range(k)]
    batch, alone = [TimeScale(SC.max_rate, LIMIT) for _ in range(k)], [TimeScale(SC.max_rate, LIMIT) for _ in range(k)]
    v = rng.choice([0.0, 0.3, 1.0, 2.2], size=k)
    kappa, slope = rng.normal(scale=0.05, size=(k, 2)), rng.normal(scale=0.01, size=(k, 2))
    for _ in range(30):
        U = np.stack([r.unscaled_rate for r in sfrs])
        step_scales(batch, SC.dt, U, np.stack([r.A for r in sfrs]), np.stack([r.formation[:, 1] for r in sfrs]), kappa, slope, v)
        for c, (ts, r) in enumerate(zip(alone, sfrs)):
            ts.step(SC.dt, r, float(v[c]), kappa[c], slope[c])
        got = np.array([[t.lam, t.lam_rate, t.sigma, t.rate] for t in batch])
        want = np.array([[t.lam, t.lam_rate, t.sigma, t.rate] for t in alone])
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))
        for r, t in zip(sfrs, batch):
            r.set_speed(t.sigma, t.rate)
        fm.step_all(sfrs, SC.dt)


def test_schedule_is_what_a_run_gives():
    duration, settle = schedule(A, TRIANGLE, LINE, SC.sfr_tolerance, SC.max_rate, SC.dt, 1.0, LIMIT)
    sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, tol=SC.sfr_tolerance, speed=0.0), TimeScale(SC.max_rate, LIMIT)
    E0, settled = sfr.error_norm, math.inf
    while not sfr.done:
        sfr.set_speed(*clock.step(SC.dt, sfr, 1.0))
        sfr.step(SC.dt)
        if settled == math.inf and sfr.error_norm <= 0.05 * E0:
            settled = sfr.elapsed
    assert duration == pytest.approx(sfr.elapsed) and settle == pytest.approx(settled)
    assert duration < fm.time_to_reach(A, LINE - TRIANGLE, SC.sfr_tolerance, SC.dt) + 60.0


def test_in_eq7s_tail_the_clock_never_runs_past_its_ceiling():
    """Near the end of a change the unscaled rates are tiny, so the lam' that holds a target's curvature
    there is huge: the state of a stress-suite episode (dense field, seed 1,000,027: 4 followers, the
    leader on a turn) where the projection drove lam from 17 to 278 s/m. lam stays within
    SIGMA_MAX / max(v_L, SPEED_FLOOR)."""
    from fleet_env.formation.clock import SIGMA_MAX, SPEED_FLOOR

    rate = np.array([[7.1e-05, 0.0007], [0.00313, -0.004358], [0.004607, -0.007292], [0.006186, -0.011727]])
    A4 = np.array([[-0.124821, -0.080877, 0.11009, -0.041178], [0.080877, -0.124524, 0.0079, 0.034599], [-0.11009, -0.0079, -0.053235, 0.012596], [0.041178, -0.034599, -0.012596, -0.011761]])
    l = np.array([[-2.510511, 2.634305, 0.217423, -2.167642]])
    kappa, dkappa = np.array([[0.173777, 0.173777, 0.000196, 0.000363]]), np.array([[-0.029653, -0.003326, -3.1e-05, -3.5e-05]])
    clock = TimeScale(SC.max_rate, LIMIT)
    clock.lam, clock.lam_rate = 9.0, 10.0
    for _ in range(6):
        step_scales([clock], SC.dt, rate[None], A4[None], l, kappa, dkappa, np.array([1.0]))
        assert 0.0 <= clock.lam <= SIGMA_MAX / max(1.0, SPEED_FLOOR)


def test_the_clock_slows_before_a_target_runs_into_a_turn():
    """The same change on a straight path, once with a turn (at the curvature whose constant formation puts
    the inner target on the bound) on the driven path ahead of the targets: the goal holds for the path
    ahead, so lam falls while the targets are still on the straight."""
    from fleet_env.formation.clock import GOAL_AHEAD

    def run(ahead_kappa):
        sfr, clock = fm.Reconfiguration(A, TRIANGLE, LINE, tol=SC.sfr_tolerance, speed=0.0), TimeScale(SC.max_rate, LIMIT)
        lam = []
        for step in range(200):
            U = sfr.unscaled_rate[None]
            ahead = np.full((1, 2, len(GOAL_AHEAD)), ahead_kappa if step >= 100 else 0.0)
            step_scales([clock], SC.dt, U, A[None], sfr.formation[None, :, 1], np.zeros((1, 2)), np.zeros((1, 2)), np.array([1.0]), ahead)
            sfr.set_speed(clock.sigma, clock.rate)
            lam.append(clock.lam)
            sfr.step(SC.dt)
        return np.array(lam)

    straight = run(0.0)
    kappa = 1.0 / (1.0 / LIMIT + 1.0)
    warned = run(kappa)
    np.testing.assert_array_equal(warned[:100], straight[:100])
    assert warned[150:].max() < 0.5 * straight[150:].min()
