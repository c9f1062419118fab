"""The leader and its targets (SPEC 2-4, 7): targets keep d_T_min on every route, never move backwards, every
reconfiguration finishes; the SFR's time scale; bounded-curvature certification of formations."""

import math

import numpy as np
import pytest

from fleet_env import formation as fm
from fleet_env import vehicle as vm
from fleet_env.config import EnvConfig
from fleet_env.formation.curved import curved_clearance, scenario_formations
from fleet_env.leader import CRAWL, Leader, Leaders
from fleet_env.scenarios.paper import PaperSpec
from fleet_env.scenarios.random import RandomSpec, turn_radius

CTRL = EnvConfig().control


def leaders_alone(scenarios, attainable=None):
    """Leaders driving their routes with no followers (the world's kinematics, its actuator limits), all
    scenarios (the same number of followers) at once, each until it is done or its horizon: per scenario
    the closest approach of any two targets or a target and the leader, the least along-path target speed
    u = (v_L + h')(1 - l kappa), and its leader (a :class:`Leader` view). ``attainable``: a dict that
    receives, per scenario, the largest r_c_min |omega_T| / v_T over targets with v_T >= 0.1 m/s
    ("curvature", eq. (22): <= 1 means attainable) and the largest v_T ("speed", eq. (21))."""
    K, sc0 = len(scenarios), scenarios[0]
    batch = Leaders(K, CTRL.gains, CTRL.limit_cycle)
    for c, sc in enumerate(scenarios):
        batch.reset_copy(c, sc, deadline=sc.horizon)
    pose, v, g = np.array([sc.leader_start for sc in scenarios], dtype=float), np.zeros(K), np.zeros(K)
    horizon = np.array([sc.horizon for sc in scenarios])
    closest, slowest = np.full(K, math.inf), np.full(K, math.inf)
    curvature, fastest = np.zeros(K), np.zeros(K)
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
        bent = np.where(tg.v >= 0.1, np.abs(tg.omega) / np.maximum(tg.v, 0.1), 0.0).max(axis=1) * sc0.vehicle.r_c_min
        curvature, fastest = np.where(on, np.maximum(curvature, bent), curvature), np.where(on, np.maximum(fastest, tg.v.max(axis=1)), fastest)
        if not (((step + 1) < horizon) & ~batch.done).any():
            break
    if attainable is not None:
        attainable["curvature"], attainable["speed"] = curvature.tolist(), fastest.tolist()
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


@pytest.mark.slow
def test_every_target_is_attainable_on_500_random_layouts_never_used():
    """Eq. (21)-(22) with the SFR's rates in the targets' motion, on the layouts the env draws from seeds
    91000-91499 (1-6 followers in turn; seeds no training or benchmark uses): every target with
    v_T >= 0.1 m/s turns at most 1 / r_c_min (+ 1 %), and v_T <= v_max. (The design bound is
    1 / (steering_margin r_c_min): the margin is what the test leaves.)"""
    from gymnasium.utils import seeding

    failures, worst = [], 0.0
    for n in range(1, 7):
        seeds = [seed for seed in range(91000, 91500) if 1 + seed % 6 == n]
        layouts = [RandomSpec(n_followers=n).build(seeding.np_random(seed)[0]) for seed in seeds]
        got = {}
        leaders_alone(layouts, got)
        for seed, sc, bent, fastest in zip(seeds, layouts, got["curvature"], got["speed"]):
            worst = max(worst, bent)
            if bent > 1.01 or fastest > sc.vehicle.v_max:
                failures.append((seed, n, round(bent, 3), round(fastest, 3)))
    assert not failures
    assert 0.5 < worst  # (the targets do turn: the check is not empty)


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


def test_the_leaders_limits_by_hand():
    """:func:`fleet_env.leader._limited`: speed within the cap, ACCEL and DECEL a step from the last, at least
    CRAWL while reconfiguring, then at most the hard bound; steering within STEER_RATE a step and the
    bound; a done leader stands still."""
    from fleet_env.leader import ACCEL, DECEL, STEER_RATE, _limited

    dt = 0.1
    v = np.array([2.0, 0.0, 0.1, 0.1, 1.0])
    gamma = np.array([0.5, -0.5, 0.0, 0.0, 0.2])
    v_prev, gamma_prev = np.array([0.5, 1.0, 0.1, 0.1, 1.0]), np.array([0.0, 0.0, 0.0, 0.0, 0.1])
    v_cap, v_safe = np.array([1.2, 1.2, 1.2, 1.2, 1.2]), np.array([5.0, 5.0, 5.0, 0.2, 5.0])
    reconfiguring = np.array([False, False, True, True, False])
    done = np.array([False, False, False, False, True])
    g_max = np.array([0.3, 0.01, 0.3, 0.3, 0.3])
    _limited(v, gamma, v_prev, gamma_prev, v_cap, v_safe, reconfiguring, done, g_max, dt)
    np.testing.assert_allclose(v, [0.5 + ACCEL * dt, 1.0 - DECEL * dt, CRAWL, 0.2, 0.0], atol=1e-15)
    np.testing.assert_allclose(gamma, [STEER_RATE * dt, -0.01, 0.0, 0.0, 0.0], atol=1e-15)


def test_the_waypoint_law_by_hand():
    """:func:`fleet_env.leader._waypoint_law`: the next waypoint within the threshold or past the current
    one (beyond the line across its heading, within 6 m), never past the last; done at a final waypoint
    with v = 0 outside a reconfiguration, when within 0.3 m, within the threshold below 0.05 m/s, or past
    it; the law towards the waypoint as a static target (SPEC 5's errors written out here in numpy)."""
    from fleet_env.control.lyapunov import LyapunovGains, errors_from_frame, lyapunov_control
    from fleet_env.leader import _waypoint_law

    g, p = LyapunovGains(), vm.VehicleParams()
    wps = np.array([[0.0, 0.0, 0.0, 1.0], [10.0, 0.0, 0.0, 1.0], [20.0, 0.0, 0.0, 0.0]])
    cases = [  # (pose, start waypoint, v_prev, reconfiguring, final v_T): waypoint and done after the call
        ([-1.0, 0.5, 0.1], 0, 0.0, False, 0.0, 1, False),  # within 2 m of waypoint 0: on to 1
        ([-3.0, 0.0, 0.0], 0, 0.0, False, 0.0, 0, False),  # 3 m short of waypoint 0 (threshold 2 m): stays
        ([12.0, 3.0, 0.0], 1, 0.0, False, 0.0, 2, False),  # past waypoint 1 (within 6 m, beyond its line): on to 2
        ([19.9, 0.0, 0.0], 2, 0.5, False, 0.0, 2, True),  # within 0.3 m of the final waypoint: done
        ([19.9, 0.0, 0.0], 2, 0.5, True, 0.0, 2, False),  # the same while reconfiguring: not done
        ([18.5, 0.0, 0.0], 2, 0.01, False, 0.0, 2, True),  # within the threshold and below 0.05 m/s: done
        ([18.5, 0.0, 0.0], 2, 0.5, False, 0.0, 2, False),  # ... but driving: not yet
        ([21.0, 4.0, 0.0], 2, 0.5, False, 0.0, 2, True),  # past the final waypoint: done
        ([19.9, 0.0, 0.0], 2, 0.0, False, 1.0, 2, False),  # a final waypoint with v_T != 0: never done
    ]
    k = len(cases)
    waypoints = np.repeat(wps[None], k, axis=0)
    waypoints[:, 2, 3] = [c[4] for c in cases]
    pose = np.array([c[0] for c in cases])
    waypoint = np.array([c[1] for c in cases])
    v_prev, reconfiguring = np.array([c[2] for c in cases]), np.array([c[3] for c in cases])
    done = np.zeros(k, dtype=bool)
    wp, v, gamma = np.empty((k, 4)), np.empty(k), np.empty(k)
    _waypoint_law(waypoints, np.full(k, 3), waypoint, pose, v_prev, np.full(k, 2.0), reconfiguring, done, g.K_d, g.K_l, g.K_o, g.K_x,
                  g.K_RT, g.K_theta, g.eps, g.e_theta_max, p.v_max, p.gamma_max, p.wheelbase, wp, v, gamma)
    assert waypoint.tolist() == [c[5] for c in cases] and done.tolist() == [c[6] for c in cases]
    np.testing.assert_array_equal(wp, waypoints[np.arange(k), waypoint])
    dx, dy, th = wp[:, 0] - pose[:, 0], wp[:, 1] - pose[:, 1], pose[:, 2]
    err = errors_from_frame(np.cos(th) * dx + np.sin(th) * dy, np.cos(th) * dy - np.sin(th) * dx, wp[:, 2] - th)
    want_v, want_g = lyapunov_control(err, wp[:, 3], np.zeros(k), g, p)
    np.testing.assert_allclose(v, want_v, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gamma, want_g, rtol=0, atol=1e-12)
