"""Designing reconfiguration matrices: certified safe on random feasible pairs, infeasible swaps raise."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from fleet_env import formation as fm

D_MIN, RATE = 2.0, 0.7


def _feasible_pair(rng):
    """Random (F_from, F_to) whose feasibility is witnessed by a random matrix of form (8)."""
    while True:
        n = int(rng.integers(2, 6))

        def formation():
            while True:
                F = np.column_stack([-rng.uniform(2, 15, n), rng.uniform(-6, 6, n)])
                if fm.min_pair(F)[0] >= 1.2 * D_MIN:
                    return F

        F_from, F_to = formation(), formation()
        witness = fm.reconfiguration_matrix(-np.exp(rng.uniform(-1.5, 1.5, n)), np.triu(rng.uniform(-2, 2, (n, n)), 1))
        if fm.certify(witness, F_from, F_to, D_MIN).safe:
            return F_from, F_to


def _brute_force(A, F_from, F_to):
    """Closest approach and largest rate component on a dense grid, straight from scipy's expm."""
    E0 = F_to - F_from
    T = np.log(1e7) / -np.max(np.diag(A))
    ts = np.linspace(0.0, T, 20_001)
    phi = expm(A * (ts[1] - ts[0]))
    E, dmin, rate = E0, np.inf, 0.0
    iu = np.triu_indices(len(A), 1)
    for _ in ts:
        F = F_to - E
        diff = F[:, None] - F[None]
        dmin = min(dmin, np.sqrt((diff**2).sum(-1))[iu].min())
        rate = max(rate, np.abs(A @ E).max())
        E = phi @ E
    return dmin, rate


@pytest.mark.slow
@settings(max_examples=50, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_designed_matrix_is_certified_safe_on_random_feasible_pairs(seed):
    F_from, F_to = _feasible_pair(np.random.default_rng(seed))
    A, cert = fm.design(F_from, F_to, D_MIN, RATE)
    fm.validate_matrix(A)  # a_i < 0, skew-symmetric
    assert cert.safe and cert.min_distance >= D_MIN
    assert cert.max_rate == pytest.approx(RATE, rel=1e-6)
    dmin, rate = _brute_force(A, F_from, F_to)
    assert dmin >= D_MIN - 1e-9
    assert dmin >= cert.min_distance - 1e-9  # the certificate is not optimistic
    assert rate <= RATE * (1 + 1e-6)
    assert cert.settling_time > 0


@pytest.mark.slow
def test_design_uses_coupling_when_uniform_convergence_is_unsafe():
    """A pair where straight-line interpolation (A = a I) brings targets too close, but a coupled A works."""
    rng = np.random.default_rng(0)
    found = 0
    for _ in range(40):
        F_from, F_to = _feasible_pair(rng)
        if fm.certify(-np.eye(len(F_from)), F_from, F_to, D_MIN).safe:
            continue
        A, cert = fm.design(F_from, F_to, D_MIN, RATE)
        assert cert.safe and np.any(A - np.diag(np.diag(A)))
        found += 1
    assert found >= 3


def test_paper_pair_designs_a_safe_matrix_and_the_paper_A_is_certified():
    A, cert = fm.design(fm.PAPER_TRIANGLE, fm.PAPER_LINE, D_MIN, 0.715)
    assert cert.safe and cert.max_rate == pytest.approx(0.715)
    assert fm.certify(fm.PAPER_A, fm.PAPER_TRIANGLE, fm.PAPER_LINE, D_MIN).safe


def test_equal_h_swap_is_infeasible_and_names_the_pair():
    F_from = np.array([[-5.0, -3.0], [-5.0, 3.0], [-10.0, 0.0]])
    F_to = np.array([[-5.0, 3.0], [-5.0, -3.0], [-10.0, 0.0]])
    with pytest.raises(fm.InfeasibleReconfiguration, match=r"\(0, 1\)") as info:
        fm.design(F_from, F_to, D_MIN, RATE)
    assert info.value.pair == (0, 1)
    assert isinstance(info.value, ValueError)


def test_end_formation_closer_than_d_min_is_infeasible():
    with pytest.raises(fm.InfeasibleReconfiguration, match="F_to.*below d_min") as info:
        fm.design(fm.PAPER_TRIANGLE, [[-5.0, 0.0], [-6.0, 0.0]], D_MIN, RATE)
    assert info.value.pair == (0, 1)


def test_no_change_and_single_target():
    A, cert = fm.design(fm.PAPER_LINE, fm.PAPER_LINE, D_MIN, RATE)
    assert cert.safe and cert.min_distance == 5.0
    A, cert = fm.design([[-5.0, 0.0]], [[-8.0, 2.0]], D_MIN, RATE)
    assert cert.safe and cert.max_rate == pytest.approx(RATE)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"d_min": -1.0}, "d_min"),
        ({"max_rate": 0.0}, "max_rate"),
        ({"F_to": [[-5.0, np.nan], [-10.0, 0.0]]}, "F_to has a non-finite"),
        ({"F_to": [[-5.0, 0.0]]}, "F_to must have 2 rows"),
    ],
)
def test_design_argument_errors(kwargs, match):
    args = {"F_from": fm.PAPER_TRIANGLE, "F_to": fm.PAPER_LINE, "d_min": D_MIN, "max_rate": RATE, **kwargs}
    with pytest.raises(ValueError, match=match):
        fm.design(**args)
