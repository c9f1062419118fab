"""The leader and its targets (SPEC 2-4, 7): targets keep d_T_min on every route, never move backwards, every
reconfiguration finishes; the SFR's time scale; bounded-curvature certification of formations."""

import math

import numpy as np
import pytest

from fleet_env import formation as fm
from fleet_env import vehicle as vm
from fleet_env.config import EnvConfig
from fleet_env.formation.curved import curved_clearance, scenario_formations
from fleet_env.leader import CRAWL, RATE_FRACTION, Leader, Leaders, TimeScale, schedule
from fleet_env.scenarios.paper import PaperSpec
from fleet_env.scenarios.random import RandomSpec, turn_radius

CTRL = EnvConfig().control


def leaders_alone(scenarios):
    """Leaders driving their routes with no followers (the world's kinematics, its actuator limits), all
    scenarios (the same number of followers) at once, each until it is done or its horizon: per scenario
    the closest approach of any two targets or a target and the leader, the least along-path target speed
    u = (v_L + h')(1 - l kappa), and its leader (a :class:`Leader` view)."""
    K, sc0 = len(scenarios), scenarios[0]
    batch = Leaders(K, CTRL.gains, CTRL.limit_cycle)
    for c, sc in enumerate(scenarios):
        batch.reset_copy(c, sc, deadline=sc.horizon)
    pose, v, g = np.array([sc.leader_start for sc in scenarios], dtype=float), np.zeros(K), np.zeros(K)
    horizon = np.array([sc.horizon for sc in scenarios])
    closest, slowest = np.full(K, math.inf), np.full(K, math.inf)
    iu, ju = np.triu_indices(sc0.n_followers + 1, 1)
    for step in range(int(horizon.max())):
        on = (step < horizon) & ~batch.done  # (a done leader stands still: nothing more to measure)
        vc, gc = batch.command(pose, v, g)
        pose, v, g = vm.step(pose, v, g, vc, gc, sc0.vehicle, sc0.dt)
        batch.after_step(pose, v, g)
        tg = fm.batch_targets(batch.store, None, v, batch.F, batch.rate, batch.accel)
        pts = np.concatenate([tg.pose[:, :, :2], pose[:, None, :2]], axis=1)
        gap = np.hypot(*np.moveaxis(pts[:, iu] - pts[:, ju], -1, 0)).min(axis=1)
        # the target's speed along the path, u = (v_L + h')(1 - l kappa) (v_T = |(u, l')| is >= 0 anyway)
        u = ((v[:, None] + batch.rate[..., 0]) * (1.0 - batch.F[..., 1] * tg.kappa)).min(axis=1)
        closest, slowest = np.where(on, np.minimum(closest, gap), closest), np.where(on, np.minimum(slowest, u), slowest)
        if not (((step + 1) < horizon) & ~batch.done).any():
            break
    return [(float(closest[c]), float(slowest[c]), Leader(batch=batch, copy=c)) for c in range(K)]


def leader_alone(sc):
    return leaders_alone([sc])[0]


@pytest.mark.slow
def test_500_random_layouts_keep_targets_apart_forward_and_finish_every_reconfiguration():
    """Seeds 0-499, 1-6 followers in turn: along turns and through reconfigurations no two targets (nor a
    target and the leader) come closer than the layout's d_min, no target ever moves backwards, every
    reconfiguration that starts ends, and the leader completes its route within the horizon."""
    failures = []
    for n in range(1, 7):
        seeds = [seed for seed in range(500) if 1 + seed % 6 == n]
        layouts = [RandomSpec(n_followers=n).build(np.random.default_rng(seed)) for seed in seeds]
        for seed, sc, (closest, slowest, L) in zip(seeds, layouts, leaders_alone(layouts)):
            unfinished = [e for e in L.events if e["end_step"] is None]
            if closest < sc.d_min or slowest < 0.0 or unfinished or not L.done:
                failures.append((seed, round(closest, 2), round(slowest, 3), len(unfinished), L.done))
    assert not failures


def test_paper_targets_forward_apart_and_both_reconfigurations_end():
    """... and the leader's wait for the narrow formation is a bounded slowdown, never a stop: from the
    moment it first cruises until its final approach it keeps at least CRAWL."""
    sc = PaperSpec().build()
    closest, slowest, L = leader_alone(sc)
    speeds = []
    L2 = Leader(sc, CTRL.gains, CTRL.limit_cycle, deadline=sc.horizon)
    pose, v, g = np.array([sc.leader_start]), np.zeros(1), np.zeros(1)
    while not L2.done:
        vc, gc = L2.command(pose[0], float(v[0]), float(g[0]))
        pose, v, g = vm.step(pose, v, g, [vc], [gc], sc.vehicle, sc.dt)
        L2.after_step(pose[0], float(v[0]), float(g[0]), sc.dt)
        speeds.append((float(v[0]), L2.route.length - L2.progress))
    speeds = np.array(speeds)
    cruising = np.flatnonzero(speeds[:, 0] >= 0.99)[0]
    middle = speeds[cruising:][speeds[cruising:, 1] > 10.0, 0]
    assert middle.min() >= CRAWL - 1e-9 and len(middle) > 800
    assert closest >= sc.d_min and slowest >= 0.0 and L.done
    assert [(e["from"], e["to"]) for e in L.events] == [("triangle", "line"), ("line", "triangle")]
    assert all(e["end_step"] is not None for e in L.events)


def test_the_time_scale_starts_at_rest_stays_smooth_and_within_the_rate_bound():
    """From sigma = sigma' = 0 the formation rate rises without a step, changes by little per step, stays
    within the design bound max_rate, and the whole change ends (|E| <= tol) sooner than eq. (7) alone."""
    sc = PaperSpec().build()
    A, F_from, F_to = fm.PAPER_A, sc.formations["triangle"], sc.formations["line"]
    sfr, scale = fm.Reconfiguration(A, F_from, F_to, tol=sc.sfr_tolerance, speed=0.0), TimeScale(sc.max_rate)
    rates = []
    while not sfr.done:
        sfr.set_speed(*scale.step(sc.dt, sfr.unscaled_rate, 1.0))
        rates.append(sfr.rate.copy())
        sfr.step(sc.dt)
    rates = np.array(rates)
    assert np.abs(rates[0]).max() < 0.01  # no step at the start: under 1.5 % of the peak
    assert np.abs(rates).max() <= sc.max_rate + 1e-12
    assert 0.6 * RATE_FRACTION * sc.max_rate < np.abs(rates).max() <= 1.05 * RATE_FRACTION * sc.max_rate  # the soft share
    assert np.abs(np.diff(rates, axis=0)).max() < 0.02  # [m/s] per 0.1 s step (0.2 m/s^2; the vehicles: 3)
    duration, settle = schedule(A, F_from, F_to, sc.sfr_tolerance, sc.max_rate, sc.dt)
    assert sfr.elapsed == pytest.approx(duration)
    assert duration < fm.time_to_reach(A, F_to - F_from, sc.sfr_tolerance, sc.dt)


def test_a_slow_leader_holds_targets_forward():
    """sigma <= v_L / max(-h'): at v_L = 0.1 m/s no target's along-path speed v_L + sigma h_i' is negative."""
    sc = PaperSpec().build()
    sfr, scale = fm.Reconfiguration(fm.PAPER_A, sc.formations["triangle"], sc.formations["line"], speed=0.0), TimeScale(sc.max_rate)
    for _ in range(300):
        sfr.set_speed(*scale.step(sc.dt, sfr.unscaled_rate, 0.1))
        assert np.min(0.1 + sfr.rate[:, 0]) >= -1e-12
        sfr.step(sc.dt)
    assert np.min(sfr.rate[:, 0]) < -0.05  # the bound does bind: a target slides back in the leader's frame


def test_time_to_reach_matches_the_closed_form_decay():
    """A diagonal A: |E(t)| = |E0| e^(a t) exactly, so the first multiple of dt below the threshold is known."""
    A = np.diag([-0.2, -0.2])
    E0 = np.array([[0.0, 3.0], [4.0, 0.0]])  # |E0| = 5
    t = fm.time_to_reach(A, E0, 0.05, 0.1)
    exact = math.log(5 / 0.05) / 0.2
    assert exact <= t < exact + 0.1 + 1e-9


def test_curved_clearance_on_a_straight_path_is_the_formation_distance():
    F = fm.PAPER_TRIANGLE
    c = curved_clearance(F[None], 1e-9)
    expected = min(fm.min_pair(F)[0], float(np.min(np.hypot(F[:, 0], F[:, 1]))))
    assert c.distance == pytest.approx(expected, abs=1e-6)


def test_curved_clearance_of_one_target_is_the_chord_of_the_tightest_arc():
    """One target 5 m straight behind the leader: the closest it comes is on a constant arc at kappa_max
    through both, whose chord is (2 / kappa) sin(5 kappa / 2)."""
    kappa = 1 / 2.83
    c = curved_clearance(np.array([[[-5.0, 0.0]]]), kappa, max_turn=math.pi / 3)
    assert c.distance == pytest.approx(2 / kappa * math.sin(5 * kappa / 2), abs=1e-9)
    assert c.pair == (0, -1)


def test_the_certificate_predicts_the_measured_echelon_failure_and_the_repair():
    """The issue's failing layout (echelon of 6, seed 50075) measured 2.09 m between targets 4 and 5 on a
    turn at eq. (30)'s radius; the certificate finds the same 2.09 m and that pair, and the draw is
    repaired by a wider leader radius (or rejected)."""
    F, narrow = fm.echelon(6, spacing=5.0, lateral=1.0), fm.line(6, 5.0)
    base = fm.leader_limits([F, narrow], 2.5, 2.83).r_c_min
    c = curved_clearance(scenario_formations({"nominal": F}, {}), 1 / base)
    assert c.distance == pytest.approx(2.09, abs=0.01) and c.pair == (4, 5)
    r = turn_radius("echelon|6|5|2.5|left")
    assert r is None or r > base


def test_paper_formations_clear_d_min_on_every_turn():
    sc = PaperSpec().build()
    lim = fm.leader_limits(list(sc.formations.values()), sc.vehicle.v_max, sc.vehicle.r_c_min)
    c = curved_clearance(scenario_formations(sc.formations, sc.matrices), lim.kappa_max)
    assert c.distance >= sc.d_min


def _time_scale_rule(ts, dt, unscaled_rate, v_leader):
    """The scalar TimeScale step as written before the batched one (frozen here as the reference)."""
    from fleet_env.leader import RATE_FRACTION, SCALE_BANDWIDTH, SIGMA_MAX

    fastest = float(np.max(np.abs(unscaled_rate)))
    goal = SIGMA_MAX if fastest == 0.0 else min(SIGMA_MAX, RATE_FRACTION * ts.max_rate / fastest)
    w = SCALE_BANDWIDTH
    ts.rate += (w * w * (goal - ts.sigma) - 2.0 * w * ts.rate) * dt
    ts.sigma = max(0.0, ts.sigma + ts.rate * dt)
    hard = math.inf if fastest == 0.0 else ts.max_rate / fastest
    back = float(np.max(-unscaled_rate[:, 0]))
    if back > 0.0:
        hard = min(hard, max(v_leader, 0.0) / back)
    if ts.sigma > hard:
        ts.sigma, ts.rate = hard, min(ts.rate, 0.0)


def test_step_scales_is_the_scalar_rule_bit_for_bit():
    """A batch of time scales stepped together (zeros of both signs, tiny and large values, rates
    that stand still, leaders at rest or backing) lands every sigma and sigma' on the scalar rule's bits."""
    from fleet_env.leader import TimeScale, step_scales

    rng = np.random.default_rng(4)
    special = [0.0, -0.0, 1e-300, -1e-300, 0.3, -0.3, 2.0]
    k = 600
    rates = rng.choice(special + list(rng.normal(size=8)), size=(k, 3, 2))
    v = rng.choice(special + [1.5], size=k)
    batch, alone = [TimeScale(0.7) for _ in range(k)], [TimeScale(0.7) for _ in range(k)]
    for a, b, sg, r in zip(batch, alone, rng.choice(special + [5.0, 12.0], size=k), rng.choice(special + [0.5, -0.5], size=k)):
        a.sigma = b.sigma = float(sg)
        a.rate = b.rate = float(r)
    for _ in range(3):
        step_scales(batch, 0.1, rates, v)
        for b, U, vl in zip(alone, rates, v.tolist()):
            _time_scale_rule(b, 0.1, U, vl)
        got = np.array([[a.sigma, a.rate] for a in batch])
        want = np.array([[b.sigma, b.rate] for b in alone])
        np.testing.assert_array_equal(got.view(np.int64), want.view(np.int64))
