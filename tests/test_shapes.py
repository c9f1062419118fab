"""Formation shapes as data and their validation."""

import numpy as np
import pytest

from fleet_env import formation as fm


def test_paper_formations_from_the_generators():
    np.testing.assert_array_equal(fm.triangle(2, 5.0, 3.0), fm.PAPER_TRIANGLE)
    np.testing.assert_array_equal(fm.line(2, 5.0), fm.PAPER_LINE)


@pytest.mark.parametrize("shape", ["triangle", "wedge", "line", "echelon", "diamond"])
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_generators_give_n_distinct_targets_behind_the_leader(shape, n):
    F = fm.make(shape, n, spacing=4.0)
    assert F.shape == (n, 2)
    assert np.all(F[:, 0] < 0)
    d, _ = fm.min_pair(F)
    assert d >= 3.0 or n == 1


def test_shape_details():
    np.testing.assert_array_equal(fm.echelon(3, 2.0, 1.0, side="left"), [[-2, 1], [-4, 2], [-6, 3]])
    np.testing.assert_array_equal(fm.diamond(3, 2.0, 1.0), [[-2, -1], [-2, 1], [-4, 0]])
    np.testing.assert_array_equal(fm.triangle(3, 2.0, 1.0), [[-2, -1], [-2, 1], [-4, -2]])
    np.testing.assert_array_equal(fm.from_offsets([(-1, 0.5)]), [[-1, 0.5]])


def test_pairwise_distances():
    d = fm.pairwise_distances(fm.PAPER_TRIANGLE)
    assert d[0, 1] == d[1, 0] == 6.0 and d[0, 0] == 0.0
    assert fm.min_pair(fm.PAPER_LINE) == (5.0, (0, 1))


@pytest.mark.parametrize(
    "bad, match",
    [
        ([[-5.0, float("nan")]], "non-finite.*row 0"),
        ([[-5.0, 1.0], [float("inf"), 0.0]], "non-finite.*row 1"),
        ([[-5.0, 1.0, 2.0]], r"shape \(N, 2\)"),
        ([[2.0, 0.0]], "h = 2.0 > 0"),
        ("abc", "offsets"),
    ],
)
def test_bad_formations_name_the_parameter(bad, match):
    with pytest.raises(ValueError, match="offsets"):
        fm.from_offsets(bad)
    with pytest.raises(ValueError, match=match):
        fm.from_offsets(bad)


def test_bad_generator_arguments():
    with pytest.raises(ValueError, match="unknown formation shape 'circle'"):
        fm.make("circle", 3)
    with pytest.raises(ValueError, match="number of followers"):
        fm.line(0)
    with pytest.raises(ValueError, match="spacing"):
        fm.triangle(2, spacing=-1.0)
    with pytest.raises(ValueError, match="side"):
        fm.echelon(2, side="up")
