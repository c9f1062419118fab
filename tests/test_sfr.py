"""SFR, eq. (5)-(18): the paper's reference numbers, Lyapunov decrease, m_12, validation."""

import numpy as np
import pytest
from scipy.linalg import expm

from fleet_env import formation as fm

TRI, LINE, A = fm.PAPER_TRIANGLE, fm.PAPER_LINE, fm.PAPER_A


def test_reference_numbers_triangle_to_line():
    c = fm.certify(A, TRI, LINE, d_min=2.0)
    assert c.min_distance == pytest.approx(4.19, abs=0.01)
    assert c.time == pytest.approx(6.0, abs=0.1)
    assert c.max_rate == pytest.approx(0.715, abs=0.01)
    assert round(c.settling_time, 1) == 22.1  # SPEC quotes 22.1 s (exact: 22.129 s)
    assert c.pair == (0, 1) and c.safe


def test_reference_numbers_line_to_triangle():
    c = fm.certify(A, LINE, TRI, d_min=2.0)
    assert c.min_distance == pytest.approx(3.55, abs=0.01)
    assert c.time == pytest.approx(4.0, abs=0.1)
    assert c.max_rate == pytest.approx(0.715, abs=0.01)
    assert round(c.settling_time, 1) == 22.1  # SPEC quotes 22.1 s (exact: 22.129 s)


def test_certificate_against_brute_force_expm():
    E0 = LINE - TRI
    ts = np.linspace(0, 60, 60_001)
    d = [np.linalg.norm(np.subtract(*(LINE - expm(A * t) @ E0))) for t in ts[::10]]
    c = fm.certify(A, TRI, LINE, d_min=2.0)
    assert c.min_distance <= min(d) + 1e-12
    assert c.min_distance == pytest.approx(min(d), abs=1e-6)
    assert not fm.certify(A, TRI, LINE, d_min=4.2).safe


def test_lyapunov_strictly_decreasing():
    """Eq. (9)-(10): V = 1/2 |E|^2 decreases strictly along the exact trajectory, and V' = E^T A E < 0."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        n = int(rng.integers(2, 7))
        Am = fm.reconfiguration_matrix(-rng.uniform(0.05, 1.0, n), np.triu(rng.normal(0, 0.5, (n, n)), 1))
        E = rng.normal(0, 5, (n, 2))
        V = [fm.lyapunov(E)]
        phi = expm(Am * 0.1)
        for _ in range(300):
            assert fm.lyapunov_rate(Am, E) < 0
            E = phi @ E
            V.append(fm.lyapunov(E))
        assert np.all(np.diff(V) < 0)


def test_lyapunov_rate_is_the_derivative():
    rng = np.random.default_rng(2)
    E = rng.normal(0, 3, (2, 2))
    h = 1e-6
    fd = (fm.lyapunov(fm.propagate(A, E, h)) - fm.lyapunov(fm.propagate(A, E, -h))) / (2 * h)
    assert fm.lyapunov_rate(A, E) == pytest.approx(fd, rel=1e-7)


def test_formation_rate_is_minus_A_E_and_matches_finite_differences():
    E0 = LINE - TRI
    t, h = 3.0, 1e-6
    f = lambda tt: LINE - fm.propagate(A, E0, tt)  # noqa: E731
    fd = (f(t + h) - f(t - h)) / (2 * h)
    np.testing.assert_allclose(fm.formation_rate(A, fm.propagate(A, E0, t)), fd, atol=1e-8)


def test_reconfiguration_steps_follow_the_closed_form_and_complete():
    r = fm.Reconfiguration(A, TRI, LINE, tol=1e-3)
    np.testing.assert_array_equal(r.formation, TRI)
    for k in range(1, 101):
        r.step(0.1)
        np.testing.assert_allclose(r.formation, LINE - fm.propagate(A, LINE - TRI, 0.1 * k), atol=1e-12)
    while not r.done:
        r.step(0.1)
    np.testing.assert_array_equal(r.formation, LINE)
    np.testing.assert_array_equal(r.rate, 0.0)
    assert 60 < r.time < 90


def test_step_all_steps_each_reconfiguration_as_alone_and_as_the_closed_form():
    """A batch of reconfigurations of two sizes at speeds 0, 1, in the power series' reach and beyond
    it, one already done: step_all gives each, bit for bit, what the per-object step gave (tensordot of
    the series, then phi @ E, frozen below), and each error follows E <- expm(A sigma dt) E."""
    A3 = fm.reconfiguration_matrix([-0.3, -0.4, -0.5], {(0, 1): 0.1, (1, 2): -0.2})
    TRI3, LINE3 = fm.triangle(3), fm.line(3)

    def batch():
        rs = [fm.Reconfiguration(A, TRI, LINE, speed=sg) for sg in (0.0, 1.0, 0.37, 2.5, 60.0)]
        rs += [fm.Reconfiguration(A3, TRI3, LINE3, speed=sg) for sg in (1.0, 4.2)]
        rs.append(fm.Reconfiguration(A, LINE, LINE, speed=1.0))  # done from the start
        return rs

    def one_at_a_time(r, dt):  # the per-object step as written before step_all (frozen as the reference)
        from fleet_env.formation.sfr import _series, _transition

        r.elapsed += dt
        if not r.done and r.speed > 0.0:
            series, norm = _series(r.A.tobytes(), len(r.A), dt)
            if r.speed * norm > 2.0:
                phi = expm(r.A * (dt * r.speed))
            elif r.speed == 1.0:
                phi = _transition(r.A.tobytes(), len(r.A), dt)
            else:
                phi = np.tensordot(r.speed ** np.arange(len(series)), series.reshape(len(series), len(r.A), len(r.A)), 1)
            r._set_error(phi @ r.E)
            r.time += dt * r.speed
            if r.done:
                r._set_error(np.zeros_like(r.E))

    together, alone = batch(), batch()
    for _ in range(30):
        before = [r.E.copy() for r in together]
        fm.step_all(together, 0.1)
        for r in alone:
            one_at_a_time(r, 0.1)
        for r, a, E0 in zip(together, alone, before):
            np.testing.assert_array_equal(r.E, a.E)
            assert r.elapsed == a.elapsed and r.time == a.time
            if not r.done:
                np.testing.assert_allclose(r.E, expm(r.A * 0.1 * r.speed) @ E0, atol=1e-12)
    assert together[0].time == 0.0 and together[0].elapsed == pytest.approx(3.0)  # speed 0: the clock stands
    np.testing.assert_array_equal(together[-1].E, 0.0)


def test_motion_all_rates_and_accelerations_are_the_derivatives_of_the_formation():
    """motion_all on a batch at several time scales sigma (and rates sigma'): f' is the central
    difference of the formation F_to - E(t) with E(t) = expm(A int sigma) E0, f'' that of f'
    (f' = -sigma A E, so f'' = -sigma^2 A^2 E - sigma' A E); a finished one is at rest."""
    sfrs = [fm.Reconfiguration(A, TRI, LINE, speed=0.0) for _ in range(3)]
    for r, (sg, sg_dot) in zip(sfrs, [(1.0, 0.0), (0.4, 0.3), (2.5, -0.8)]):
        r.set_speed(sg, sg_dot)
    F, rate, accel, goal = fm.motion_all(sfrs)
    h = 1e-4
    for r, f, f1, f2, g in zip(sfrs, F, rate, accel, goal):
        sg, sg_dot = r.speed, r.speed_rate

        def E_at(t):  # the clock advanced by int_0^t (sg + sg_dot s) ds
            return expm(A * (sg * t + 0.5 * sg_dot * t * t)) @ r.E

        def rate_at(t):
            return -(sg + sg_dot * t) * (A @ E_at(t))

        np.testing.assert_array_equal(f, LINE - r.E)
        np.testing.assert_array_equal(g, LINE)
        np.testing.assert_allclose(f1, -(E_at(h) - E_at(-h)) / (2 * h), atol=1e-7)
        np.testing.assert_allclose(f2, (rate_at(h) - rate_at(-h)) / (2 * h), atol=1e-7)
    done = fm.Reconfiguration(A, LINE, LINE, speed=1.0)
    _, rate, accel, _ = fm.motion_all([done])
    np.testing.assert_array_equal(rate, 0.0)
    np.testing.assert_array_equal(accel, 0.0)


def test_m12_for_the_fig9_gains():
    A9 = fm.reconfiguration_matrix([-0.5, -1.0], {(0, 1): -0.5})
    np.testing.assert_array_equal(A9, [[-0.5, -0.5], [0.5, -1.0]])
    assert fm.pair_coefficient(A9) == pytest.approx(1.0)


def test_condition_18_lower_bounds_the_distance_at_its_minimum():
    """At the time of closest approach eq. (16) holds, so |m e_f1 + e^n_f12| >= |e_f12| >= d_T_min (eq. (18))."""
    E0 = LINE - TRI
    c = fm.certify(A, TRI, LINE, d_min=2.0)
    E = fm.propagate(A, E0, c.time)
    F = LINE - E
    e12 = F[0] - F[1]
    m = fm.pair_coefficient(A)
    lhs16 = e12 @ (m * E[0] + (LINE[0] - LINE[1]))
    assert lhs16 == pytest.approx(e12 @ e12, rel=1e-6)  # eq. (16) at the extremum
    holds, lhs = fm.pair_condition(A, E, LINE, 2.0)
    assert holds and lhs >= np.linalg.norm(e12) - 1e-9
    assert not fm.pair_condition(A, E, LINE, lhs + 0.1)[0]


@pytest.mark.parametrize(
    "bad, match",
    [
        ([[0.1, 0.0], [0.0, -1.0]], "a_1 = 0.1 must be < 0"),
        ([[-1.0, 0.0], [0.0, 0.0]], "a_2 = 0.0 must be < 0"),
        ([[-1.0, 0.3], [0.3, -1.0]], "skew-symmetric"),
        ([[-1.0, 0.3]], "square"),
        ([[-1.0, np.nan], [0.0, -1.0]], "non-finite"),
    ],
)
def test_bad_matrices(bad, match):
    with pytest.raises(ValueError, match=match):
        fm.validate_matrix(bad)
    with pytest.raises(ValueError, match=match):
        fm.Reconfiguration(bad, TRI, LINE)


def test_reconfiguration_argument_errors():
    with pytest.raises(ValueError, match="F_to must have 2 rows"):
        fm.Reconfiguration(A, TRI, fm.line(3))
    with pytest.raises(ValueError, match="F_from has a non-finite"):
        fm.Reconfiguration(A, [[-5.0, np.nan], [-5.0, 3.0]], LINE)
    with pytest.raises(ValueError, match="A is 2x2"):
        fm.Reconfiguration(A, fm.line(3), fm.triangle(3))


def test_eq18_is_necessary_only_and_certify_is_the_exact_test():
    """With the Fig. 9 gains and d_T_min = 0.95 m, eq. (18) holds at the start while the exact trajectory
    brings the targets to 0.894 m: eq. (18) cannot certify safety, certify does."""
    A = fm.reconfiguration_matrix([-0.5, -1.0], {(0, 1): -0.5})
    F_from, F_to = np.array([[-2.0, -1.0], [-2.0, 1.0]]), np.array([[-1.5, 0.0], [-2.5, 0.0]])
    holds, lhs = fm.pair_condition(A, F_to - F_from, F_to, 0.95)
    cert = fm.certify(A, F_from, F_to, d_min=0.95)
    assert holds and lhs == pytest.approx(np.sqrt(3.25))
    assert cert.min_distance == pytest.approx(0.894427191, abs=1e-6) and not cert.safe
