"""Trajectory buffer and virtual targets, eq. (2)-(4), against closed forms and finite differences."""

import math

import numpy as np
import pytest

from fleet_env import formation as fm
from fleet_env import vehicle as vm

DT = 0.1


def _drive(buffer, kappa_of_t, v, t0, t1, dt=DT):
    t = t0
    while t < t1 - 1e-12:
        buffer.extend(kappa_of_t(t), v * dt)
        t += dt


def test_prefill_is_a_straight_line_behind_the_start():
    buf = fm.TrajectoryBuffer((2.0, 1.0, 0.5), prefill=20.0)
    pose, kappa = buf.pose_at([-10.0, -20.0, -25.0])
    for h, p in zip([-10.0, -20.0, -25.0], pose):
        np.testing.assert_allclose(p, [2 + h * math.cos(0.5), 1 + h * math.sin(0.5), 0.5], atol=1e-12)
    np.testing.assert_array_equal(kappa, 0.0)
    with pytest.raises(ValueError, match="ahead of the leader"):
        buf.pose_at([0.5])


def test_buffer_is_exact_on_a_circle_and_matches_the_vehicle_model():
    """The head follows the leader's own integration; any point on the arc is exact."""
    P = vm.VehicleParams(actuator=vm.ActuatorLimits(None, None))  # eq. (1) as printed
    gamma = 0.35
    kappa = math.tan(gamma) / P.wheelbase
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=5.0, keep=100.0)
    pose = np.zeros((1, 3))
    for _ in range(80):
        pose, v, g = vm.step(pose, [0.0], [0.0], [1.5], [gamma], P, DT)
        buf.extend(float(vm.curvature(g[0], P.wheelbase)), float(v[0]) * DT)
    np.testing.assert_allclose(buf.head, pose[0], atol=1e-12)
    r = 1 / kappa
    for h in np.linspace(-11.9, 0.0, 37):
        s = buf.s_head + h
        p, k = buf.query(s)
        np.testing.assert_allclose(p[:2], [r * math.sin(s / r), r - r * math.cos(s / r)], atol=1e-9)
        assert k == pytest.approx(kappa)


def test_buffer_memory_is_bounded_and_exact_within_keep():
    bounded = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=15.0, keep=20.0)
    full = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=15.0, keep=1e9)
    rng = np.random.default_rng(0)
    for k in range(20_000):
        kappa = float(rng.uniform(-0.3, 0.3))
        bounded.extend(kappa, 0.25)
        full.extend(kappa, 0.25)
    assert len(full.segments) == 20_001
    assert len(bounded.segments) <= 20.0 / 0.25 + 2  # what covers the last `keep` metres
    assert bounded.s_tail <= bounded.s_head - 20.0
    h = np.linspace(-20.0, 0.0, 101)
    np.testing.assert_array_equal(bounded.pose_at(h)[0], full.pose_at(h)[0])
    np.testing.assert_array_equal(bounded.pose_at(h)[1], full.pose_at(h)[1])


def test_many_records_answer_queries_as_one_record_each():
    """Trajectories with several copies, each driven differently (with pruning and compaction), answer a
    batched query as separate one-copy records do, behind the oldest stored point included."""
    rng = np.random.default_rng(5)
    store = fm.Trajectories(3, capacity=8)
    bufs = [fm.TrajectoryBuffer((1.0, -2.0, 0.3 * c), prefill=12.0, keep=12.0, store=store, copy=c) for c in range(3)]
    alone = [fm.TrajectoryBuffer((1.0, -2.0, 0.3 * c), prefill=12.0, keep=12.0) for c in range(3)]
    for _ in range(400):
        for b, a in zip(bufs, alone):
            kappa, ds = float(rng.choice([-0.3, 0.0, 0.2])), float(rng.uniform(0.0, 0.3))
            b.extend(kappa, ds)
            a.extend(kappa, ds)
    h = np.concatenate([np.linspace(-30.0, 0.0, 61), [-40.0]])
    pose, kappa = store.query(store.s_head[:, None] + h[None, :])
    for c, a in enumerate(alone):
        p1, k1 = a.pose_at(h)
        np.testing.assert_array_equal(pose[c], p1)
        np.testing.assert_array_equal(kappa[c], k1)
        np.testing.assert_array_equal(bufs[c].segments, a.segments)
    assert (kappa[:, -1] == 0.0).all()  # behind the oldest kept point: straight on
    with pytest.raises(ValueError, match="ahead of the leader"):
        bufs[0].pose_at([0.5])


def test_virtual_targets_agree_with_the_vectorised_equations():
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=20.0)
    _drive(buf, lambda t: 0.25 if t < 3.0 else -0.1, 2.0, 0.0, 6.0)
    F = np.array([[-5.0, -3.0], [-5.0, 3.0], [-10.0, 0.0]])
    rate = np.array([[0.1, -0.2], [0.0, 0.3], [-0.2, 0.0]])
    accel = np.array([[0.01, 0.05], [0.0, -0.02], [0.03, 0.0]])
    for fr, fa in ((None, None), (rate, None), (rate, accel)):
        tg = fm.virtual_targets(buf, 1.7, F, fr, fa)
        leader, kappa = buf.pose_at(F[:, 0])
        v, omega, beta = fm.target_velocities(1.7, kappa, F, fr, fa)
        np.testing.assert_allclose(tg.pose, fm.target_poses(leader, F, beta), atol=1e-12)
        if fr is None:
            np.testing.assert_array_equal(beta, 0.0)
        np.testing.assert_allclose(tg.v, v, atol=1e-12)
        np.testing.assert_allclose(tg.omega, omega, atol=1e-12)
        np.testing.assert_array_equal(tg.kappa, kappa)


def test_straight_motion_merges_segments():
    buf = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=10.0)
    for _ in range(1000):
        buf.extend(0.0, 0.2)
    assert len(buf.segments) == 1
    np.testing.assert_allclose(buf.head, [200.0, 0.0, 0.0], atol=1e-9)


def test_target_poses_eq2():
    leader = np.array([[1.0, 2.0, 0.3], [0.0, 0.0, -1.0]])
    F = np.array([[-5.0, 2.0], [-5.0, -3.0]])
    T = fm.target_poses(leader, F)
    np.testing.assert_allclose(T[0], [1 - 2 * math.sin(0.3), 2 + 2 * math.cos(0.3), 0.3])
    np.testing.assert_allclose(T[1], [0 + 3 * math.sin(-1.0), 0 - 3 * math.cos(-1.0), -1.0])


def _kappa_path(kind):
    if kind == "straight":
        return lambda t: 0.0
    if kind == "circle":
        return lambda t: 1.0 / 8.0
    return lambda t: 0.2 * math.sin(0.4 * t)  # S-shaped


@pytest.mark.parametrize("kind", ["straight", "circle", "s-curve"])
@pytest.mark.parametrize("reconfiguring", [False, True])
def test_target_velocities_match_finite_differences(kind, reconfiguring):
    """eq. (3)-(4) (and their reconfiguration form) against central differences of eq. (2) poses.

    The leader drives at v_L along piecewise arcs; the formation is either constant or moved by the SFR
    (exact in time). The target's velocity along theta_T must be v_T, none across it, its yaw rate
    omega_T (eq. (4) plus beta' of the lateral motion).
    """
    v_L = 1.8
    kappa_of = _kappa_path(kind)
    F_from, F_to = fm.PAPER_TRIANGLE, fm.PAPER_LINE
    A = fm.PAPER_A
    dt_fine = 1e-3  # leader recorded with fine arcs so that targets sit well inside segments

    def formation(t):
        if not reconfiguring:
            return F_from, np.zeros_like(F_from), np.zeros_like(F_from)
        E = fm.propagate(A, F_to - F_from, t)
        return F_to - E, fm.formation_rate(A, E), -A @ (A @ E)  # f, f' = -A E, f'' = -A E' = -A^2 E

    # targets at t = 12 s +/- eps (leader time; the SFR clock is t_c +/- eps), from buffers recorded to then
    t_c, eps = 4.0, 0.05
    poses = []
    for tau in (-eps, eps):
        b = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=30.0, keep=60.0)
        _drive(b, kappa_of, v_L, 0.0, 12.0 + tau, dt=dt_fine)
        poses.append(fm.virtual_targets(b, v_L, *formation(t_c + tau)).pose)
    b = fm.TrajectoryBuffer((0.0, 0.0, 0.0), prefill=30.0, keep=60.0)
    _drive(b, kappa_of, v_L, 0.0, 12.0, dt=dt_fine)
    F, Fdot, Fddot = formation(t_c)
    tg = fm.virtual_targets(b, v_L, F, Fdot, Fddot)
    fd_xy = (poses[1][:, :2] - poses[0][:, :2]) / (2 * eps)
    fd_th = vm.wrap_angle(poses[1][:, 2] - poses[0][:, 2]) / (2 * eps)
    th = tg.pose[:, 2]
    tangent = np.stack([np.cos(th), np.sin(th)], 1)
    normal = np.stack([-np.sin(th), np.cos(th)], 1)
    tol = 2e-3
    # the target moves along its heading (theta_T turns by beta = atan2(l', u) while l changes) at v_T
    np.testing.assert_allclose(np.sum(fd_xy * tangent, 1), tg.v, atol=tol)
    np.testing.assert_allclose(np.sum(fd_xy * normal, 1), 0.0, atol=tol)
    np.testing.assert_allclose(fd_th, tg.omega, atol=tol)
    np.testing.assert_allclose(tg.velocity, fd_xy, atol=tol)
    if reconfiguring:
        assert np.abs(Fdot).max() > 0.1  # the rates matter here
    if kind != "straight":
        assert np.abs(tg.kappa).max() > 0.05


def test_records_extended_together_equal_each_record_alone():
    """Five records in one store, extended together (some standing still, curvatures repeating so arcs
    merge, a small capacity so rows move and the arrays double), hold and answer what five records of
    their own do."""
    from fleet_env.formation.trajectory import Trajectories, TrajectoryBuffer

    rng = np.random.default_rng(2)
    K = 5
    store = Trajectories(K, capacity=4)
    starts = rng.uniform(-5, 5, (K, 3))
    for c in range(K):
        store.reset(c, starts[c], prefill=6.0, keep=8.0)
    alone = [TrajectoryBuffer(starts[c], prefill=6.0, keep=8.0) for c in range(K)]
    for _ in range(300):
        kappa = rng.choice([0.0, 0.1, -0.2, 0.05], K)
        ds = np.where(rng.random(K) < 0.2, 0.0, rng.uniform(0.0, 0.3, K))
        store.extend(kappa, ds)
        for c in range(K):
            alone[c].extend(float(kappa[c]), float(ds[c]))
    for c in range(K):
        np.testing.assert_array_equal(store.segments(c), alone[c].segments)
        np.testing.assert_array_equal(store.head[c], alone[c].head)
        s = alone[c].s_head - rng.uniform(0, 12, 20)
        np.testing.assert_array_equal(store.query(s[None], np.array([c]))[0][0], alone[c].query(s)[0])
    with pytest.raises(ValueError, match="copy 3"):
        store.extend(np.zeros(K), [0.1, 0.1, 0.1, -0.1, 0.1])


def test_queries_over_many_copies_find_what_each_copy_finds():
    """Many copies: every copy's poses and curvatures at arc lengths along and behind its record (at
    its head, exactly at a segment's start), exactly what a query of that copy alone gives."""
    from fleet_env.formation.trajectory import Trajectories

    rng = np.random.default_rng(8)
    K = 25
    store = Trajectories(K, capacity=8)
    for c in range(K):
        store.reset(c, rng.uniform(-5, 5, 3), prefill=5.0, keep=float(rng.uniform(3.0, 30.0)))
    for _ in range(250):
        store.extend(rng.choice([0.0, 0.15, -0.1], K), rng.uniform(0.0, 0.4, K))
    s = store.s_head[:, None] - rng.uniform(0.0, 40.0, (K, 30))
    s[:, 0] = store.s_head  # at the head itself
    s[:, 1] = store.s0[np.arange(K), store.hi - 1]  # exactly at a segment's start
    pose, kappa = store.query(s)
    for c in range(K):
        p1, k1 = store.query(s[c : c + 1], np.array([c]))
        np.testing.assert_array_equal(pose[c], p1[0])
        np.testing.assert_array_equal(kappa[c], k1[0])
    nan = s.copy()
    nan[3, 4] = np.nan  # never another copy's row: rejected, naming the copy
    with pytest.raises(ValueError, match="copy 3"):
        store.query(nan)
    import pickle

    again = pickle.loads(pickle.dumps(store))  # (the record survives pickling)
    again.extend(np.full(K, 0.05), np.full(K, 0.3))
    store.extend(np.full(K, 0.05), np.full(K, 0.3))
    for a, b in zip(again.query(s), store.query(s)):
        np.testing.assert_array_equal(a, b)


def test_extend_refuses_a_wrong_number_of_values_and_changes_nothing():
    store = fm.Trajectories(2)
    for c in range(2):
        store.reset(c, (0.0, 0.0, 0.0), prefill=5.0)
    before = (store.s_head.copy(), store.head.copy(), store.hi.copy())
    for kappa, ds in (([0.0], [0.1, 0.1]), ([0.0, 0.0], [0.1]), ([0.0, 0.0, 0.0], [0.1, 0.1, 0.1])):
        with pytest.raises(ValueError, match="one kappa and one ds per copy"):
            store.extend(kappa, ds)
    with pytest.raises(ValueError, match="copy 1"):
        store.extend([0.0, 0.0], [0.1, -0.1])
    for a, b in zip(before, (store.s_head, store.head, store.hi)):
        np.testing.assert_array_equal(a, b)
