"""The expert's target estimate over a lossy, late, noisy link (fleet_env.control.estimator), its lidar memory
(fleet_env.control.perception) and its yielding to vehicles ahead."""

import math

import numpy as np
import pytest

import fleet_env
from baselines.expert import ExpertPolicy
from fleet_env.conditions import ConditionsConfig
from fleet_env.control.estimator import TargetEstimator, along_track_gain, arc, kalman_gain
from fleet_env.control.expert import open_side, yield_factor
from fleet_env.control.perception import MEMORY_S, PRIOR_RADIUS, WEDGE_MAX, ScanMemory, unseen_wedges
from fleet_env.vehicle import VehicleParams

P = VehicleParams()


def test_arc_is_the_circle_and_the_line():
    x, y, th = arc(1.0, 2.0, 0.3, 2.0, 0.5, 1.5)  # radius 4 about (1, 2) + 4 (-sin 0.3, cos 0.3)
    cx, cy = 1.0 - 4.0 * math.sin(0.3), 2.0 + 4.0 * math.cos(0.3)
    assert th == pytest.approx(0.3 + 0.75)
    assert (x, y) == pytest.approx((cx + 4.0 * math.sin(th), cy - 4.0 * math.cos(th)))
    assert arc(1.0, 2.0, 0.3, 2.0, 0.0, 1.5) == pytest.approx((1.0 + 3.0 * math.cos(0.3), 2.0 + 3.0 * math.sin(0.3), 0.3))


def test_the_gains_are_the_kalman_filters_fixed_points():
    assert kalman_gain(0.1, 0.0) == 1.0
    assert kalman_gain(1.0, 1.0) == pytest.approx((math.sqrt(5.0) - 1.0) / 2.0)  # P = golden ratio, K = P / (P + 1)
    np.testing.assert_array_equal(along_track_gain(0.5, 0.0, 0.0, 0.1), np.eye(2))
    dt, q, r = 0.1, 0.3, (0.05, 0.2)
    K = along_track_gain(q, *r, dt)
    F, G = np.array([[1.0, dt], [0.0, 1.0]]), np.array([[dt * dt / 2], [dt]])
    Q, R = q * q * G @ G.T, np.diag(np.square(r))
    # the prior P- = F P F' + Q with P = (I - K) P-, and K = P- (P- + R)^-1: solve for P- from K and check
    prior = np.linalg.solve(np.eye(2) - K, np.eye(2)) @ K @ R  # K (P- + R) = P-  =>  P- = (I - K)^-1 K R
    np.testing.assert_allclose(F @ ((np.eye(2) - K) @ prior) @ F.T + Q, prior, rtol=1e-6, atol=1e-12)


def _estimator(**cond):
    return TargetEstimator(1, ConditionsConfig(**cond), 0.1, P.wheelbase, P.r_c_min)


def test_on_the_ideal_link_the_estimate_is_the_observation_itself():
    est = _estimator()
    a = [np.array([0.3]), np.array([-0.1]), np.array([0.05]), np.array([1.0]), np.array([0.1])]
    out = est.estimate([0], *a, np.array([0.0]), np.array([1.0]), np.array([0.0]))
    assert all(o is x for o, x in zip(out, a))


def test_a_late_broadcast_is_predicted_along_its_arc():
    """Latency alone: the target 0.3 s ago, on a constant arc, predicted to now exactly."""
    est = _estimator(latency_steps=3)
    then = (np.array([0.0]), np.array([0.0]), np.array([0.2]))
    now = arc(*then, 1.2, 0.3, 0.3)
    got = est.estimate([0], *then, np.array([1.2]), np.array([0.3]), np.array([0.3]), np.array([0.0]), np.array([0.0]))
    np.testing.assert_allclose(np.concatenate(got[:3]), np.concatenate(now), atol=1e-12)


def test_the_filter_smooths_a_noisy_speed_without_bias():
    """A target ahead at a steady 1 m/s, the follower beside it at the same speed (the target stays put in
    its frame), broadcast speed noise 0.2 m/s: the estimated speed is within 0.05 m/s of the truth after the
    filter settles, its spread under a quarter of the noise, its mean within 0.01 m/s."""
    est = _estimator(broadcast_speed_std=0.2)
    rng = np.random.default_rng(0)
    speeds = []
    for k in range(600):
        v = 1.0 + rng.normal(0.0, 0.2)
        out = est.estimate([0], np.array([2.0]), np.array([0.0]), np.array([0.0]), np.array([v]), np.array([0.0]),
                           np.array([0.0]), np.array([1.0]), np.array([0.0]))
        speeds.append(float(out[3][0]))
    s = np.array(speeds[100:])
    assert abs(s.mean() - 1.0) < 0.01 and s.std() < 0.05 and np.abs(s - 1.0).max() < 0.15


@pytest.mark.parametrize("condition", [{"packet_loss": 0.2}, {"broadcast_speed_std": 0.2}, {"localisation_position_std": 0.1}])
def test_a_lossy_or_noisy_link_barely_moves_the_experts_speed_commands(condition):
    """On paper the expert's speed command moves by more than 0.05 m/s in a step not much more often than on
    the ideal link (within 30 of its ~1,300 steps x 2 followers; the expert that used the last broadcast as
    if it were now moved that much on hundreds of steps under these conditions), while the leader drives
    its route."""

    def big_steps(cond):
        env = fleet_env.parallel_env("paper", conditions=cond)
        expert = ExpertPolicy(env)
        obs, infos = env.reset(seed=0)
        commands = []
        while env.agents and not infos["follower_0"]["leader_done"]:
            actions = expert.act(obs, infos)
            commands.append(env.action_map.commands(np.stack([actions[a] for a in env.possible_agents]), env.engine.v[0, 1:], env.engine.gamma[0, 1:])[0])
            obs, _, _, _, infos = env.step(actions)
        return int(np.sum(np.abs(np.diff(np.asarray(commands), axis=0)) > 0.05))

    assert big_steps(condition) <= big_steps({}) + 30


def test_a_box_seen_a_point_at_a_time_is_remembered_and_given_depth():
    """A box face 4 m ahead, hit by one beam a step at three places across it (the follower at rest): one
    obstacle contains every hit and lies behind the face; after MEMORY_S without a hit it is gone."""
    bearings = np.linspace(-math.pi, math.pi, 64, endpoint=False)
    mem = ScanMemory(bearings, 10.0, 0.1, P)
    ahead = int(np.argmin(np.abs(bearings)))
    hits = []
    for j in (ahead - 1, ahead, ahead + 1):
        ranges = np.full(64, 10.0)
        ranges[j] = 4.0 / math.cos(bearings[j])  # the face x = 4 m (from the footprint centre)
        hits.append((4.0 + P.center_offset, 4.0 * math.tan(bearings[j])))
        ell = mem.update("f", ranges, np.zeros((0, 2)), 0.0, 0.0)
    assert len(ell) == 1
    cx, cy, a, b, om = ell[0]
    for x, y in hits:
        u = (x - cx) * math.cos(om) + (y - cy) * math.sin(om)
        w = -(x - cx) * math.sin(om) + (y - cy) * math.cos(om)
        assert (u / a) ** 2 + (w / b) ** 2 <= 1.0 + 1e-9
    assert cx > 4.0 + P.center_offset + 0.5 * PRIOR_RADIUS  # its centre behind the face
    for _ in range(int(MEMORY_S / 0.1) + 1):
        ell = mem.update("f", np.full(64, 10.0), np.zeros((0, 2)), 0.0, 0.0)
    assert len(ell) == 0


def test_a_hit_stands_for_the_surface_half_way_to_its_neighbouring_beams():
    bearings = np.linspace(-math.pi, math.pi, 16, endpoint=False)  # 22.5 deg apart
    ahead = int(np.argmin(np.abs(bearings)))
    near = unseen_wedges(np.array([2.0]), bearings, np.array([ahead]))  # half-way: +-11.25 deg at 2 m
    half = math.pi / 16
    np.testing.assert_allclose(near, 2.0 * np.array([[math.cos(a), math.sin(a)] for a in (-half, -half / 2, half / 2, half)]), atol=1e-12)
    far = unseen_wedges(np.array([9.0]), bearings, np.array([ahead]))  # 9 tan(11.25 deg) = 1.8 m: capped
    assert np.abs(far[:, 1]).max() == pytest.approx(WEDGE_MAX) and np.hypot(*far.T) == pytest.approx(9.0)
    edge = unseen_wedges(np.array([2.0]), np.linspace(-0.5, 0.5, 5), np.array([0]))  # a 1 rad view: the edge's one neighbour
    assert np.abs(np.arctan2(edge[:, 1], edge[:, 0]) + 0.5).max() == pytest.approx(0.125)


def test_an_unseen_part_is_forgotten_once_a_beam_sees_through_it_a_hit_is_not():
    """A box face 6 m ahead hit by the beam ahead: the hit and 4 points of its unseen wedge, the fit spanning
    +-6 tan(11.25 deg) across the beam. Then beams turned by half their spacing see to 10 m at +-11.25 deg:
    the wedge's two outer points are free space now; its inner two (0.59 m from those beams) and the hit stay."""
    bearings = np.linspace(-math.pi, math.pi, 16, endpoint=False)
    mem = ScanMemory(bearings, 10.0, 0.1, P)
    ranges = np.full(16, 10.0)
    ranges[int(np.argmin(np.abs(bearings)))] = 6.0
    (_, _, a, b, _), = mem.update("f", ranges, np.zeros((0, 2)), 0.0, 0.0)
    assert max(a, b) >= 6.0 * math.tan(math.pi / 16)
    mem.bearings = bearings + math.pi / 16
    assert len(mem.update("f", np.full(16, 10.0), np.zeros((0, 2)), 0.0, 0.0)) == 1
    pts, _, solid = mem.points["f"]
    bearing = np.degrees(np.arctan2(pts[:, 1], pts[:, 0] - P.center_offset))
    assert solid.tolist() == [True, False, False]
    np.testing.assert_allclose(np.sort(bearing), [-5.625, 0.0, 5.625], atol=1e-9)
    mem.bearings = bearings  # the beam ahead again, now reading past the hit: a hit is a surface once seen
    mem.update("f", np.full(16, 10.0), np.zeros((0, 2)), 0.0, 0.0)
    pts, _, solid = mem.points["f"]
    assert solid.tolist() == [True, False, False]


def test_wedges_do_not_depend_on_how_the_bearings_are_ordered_or_wrapped():
    bearings = np.linspace(-math.pi, math.pi, 16, endpoint=False)
    ahead, ranges = int(np.argmin(np.abs(bearings))), np.array([2.0, 3.0])
    want = unseen_wedges(ranges, bearings, np.array([ahead, 0]))
    order = np.random.default_rng(0).permutation(16)  # beam j of the shuffled scan is beam order[j]
    where = np.argsort(order)
    np.testing.assert_allclose(unseen_wedges(ranges, bearings[order], where[[ahead, 0]]), want, atol=1e-9)
    turned = bearings.copy()
    turned[[0, 3]] += [4.0 * math.pi, -2.0 * math.pi]  # the same directions, written more than a turn apart
    turned = unseen_wedges(ranges, turned, np.array([ahead, 0]))
    np.testing.assert_allclose(turned, want, atol=1e-9)
    assert unseen_wedges(np.array([2.0]), np.array([0.0]), np.array([0])).shape == (0, 2)  # one beam: no neighbours


def test_the_lidar_expert_goes_round_an_obstacle_dead_ahead_on_the_open_side_only_when_it_starts():
    env = fleet_env.parallel_env("paper")
    expert = ExpertPolicy(env, "lidar")
    expert.reset(seed=0)
    L, n = expert.layout, len(expert.agents)
    flat = np.zeros((n, env.observation_space(env.possible_agents[0]).shape[0]), dtype=np.float32)
    nb = flat[:, L["neighbours"]].reshape(n, -1, 4)
    nb[:] = [20.0, 0.0, 0.0, 0.0]  # no vehicle near
    nb[:, 0] = [0.5, 3.0, 0.0, 0.0]  # one on the left: round on the right
    flat[:, L["neighbours"]] = nb.reshape(n, -1)
    rows = list(range(n))
    ahead = np.array([[7.0, 0.4, 1.5, 1.0, 0.0]] * n)
    line = np.array([[[0.0, 0.0], [0.5, 0.0], [3.0, 0.0], [9.0, 0.2]]] * n)
    m = np.ones(n, dtype=int)
    expert.selector.m[rows], expert.selector.started[rows] = 1, [True, False]
    target, paths = line[:, 1], line[:, 2:]  # (the follower at the origin, line[:, 0])
    got = expert._open_sides(rows, ahead, m, target, paths, flat)
    assert got.tolist() == [-1, 1] and expert.selector.m[rows].tolist() == [-1, 1]  # only where it started
    expert.selector.started[rows] = True
    aside = ahead.copy()
    aside[:, 1] = 2.5  # off the heading: the paper's rule stands
    assert expert._open_sides(rows, aside, m, target, paths, flat).tolist() == [1, 1]
    assert expert._open_sides(rows, ahead, m, target, paths[:, :0], flat).tolist() == [-1, -1]  # no path ahead: the follower -> target line


def test_the_open_side_is_away_from_the_nearer_vehicle():
    missing = [20.0, 0.0, 0.0, 0.0]
    left, right, far_right = [1.0, 3.0, 0.0, 0.0], [0.0, -2.5, 0.0, 0.0], [0.0, -6.0, 0.0, 0.0]
    got = open_side(np.array([[left, missing], [right, missing], [left, far_right], [missing, missing]]))
    assert got.tolist() == [-1, 1, -1, 1]  # round on the right, the left, the right (the farther), the left


def test_the_points_of_observed_vehicles_are_not_obstacles():
    bearings = np.linspace(-math.pi, math.pi, 16, endpoint=False)
    mem = ScanMemory(bearings, 10.0, 0.1, P)
    ranges = np.full(16, 10.0)
    ranges[int(np.argmin(np.abs(bearings)))] = 4.0
    assert len(mem.update("f", ranges, np.array([[4.5, 0.0]]), 0.0, 0.0)) == 0
    assert len(mem.update("g", ranges, np.zeros((0, 2)), 0.0, 0.0)) == 1


def test_a_follower_gives_way_to_a_vehicle_it_closes_in_on_ahead_only():
    missing = [20.0, 0.0, 0.0, 0.0]
    closing = [2.4, 0.5, -0.8, 0.0]  # ahead, 2.45 m, approaching at 0.8 m/s
    beside = [0.0, 2.5, 0.0, 0.0]  # in formation beside: no relative motion
    behind = [-2.4, 0.0, 0.8, 0.0]  # a vehicle closing in from behind: its business
    steady = [3.0, 0.0, 0.0, 0.0]  # 3 m ahead, holding its distance
    got = yield_factor(np.array([[closing, missing], [beside, missing], [behind, missing], [steady, missing]]))
    assert got[0] == pytest.approx((math.hypot(2.4, 0.5) - 1.8) / 1.2) and list(got[1:]) == [1.0, 1.0, 1.0]


def test_over_lost_packets_the_speed_moves_on_at_the_broadcasts_rate():
    """Packet loss alone, a target braking at 1 m/s^2: broadcasts at 1.0 and 0.9 m/s (one step apart), then
    two lost: the speed fed forward is 0.9 - 0.2 * TREND_GAIN-filtered rate, not the stale 0.9; with
    latency alone (the age always the latency) the broadcast's own speed is fed forward."""
    from fleet_env.control.estimator import TREND_GAIN

    est = _estimator(packet_loss=0.2)
    zero, one = np.array([0.0]), np.array([1.0])
    for v, age in ((1.0, 0.0), (0.9, 0.0), (0.9, 0.1), (0.9, 0.2)):
        out = est.estimate([0], np.array([2.0]), zero, zero, np.array([v]), zero, np.array([age]), one, zero)
    rate = TREND_GAIN * (0.9 - 1.0) / 0.1
    assert out[3][0] == pytest.approx(0.9 + rate * 0.2)
    late = _estimator(latency_steps=3)
    for v in (1.0, 0.9, 0.8):
        out = late.estimate([0], np.array([2.0]), zero, zero, np.array([v]), zero, np.array([0.3]), one, zero)
    assert out[3][0] == pytest.approx(0.8)
