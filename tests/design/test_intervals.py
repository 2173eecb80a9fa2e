"""find_intervals: safe intervals of a known verdict, ends on the safe side within tol."""

from __future__ import annotations

import numpy as np
import pytest

from caster_bench.chart.inverse import find_intervals


@pytest.mark.parametrize('n', [5, 21, 101])
def test_intervals_of_a_known_verdict(n):
    truth = [(0.13, 0.41), (0.77, 1.0)]      # safe where x is in one of these

    def judge(xs):
        xs = np.asarray(xs)
        return np.any([(xs >= a) & (xs <= b) for a, b in truth], axis=0)
    iv = find_intervals(0.0, 1.0, n, 1e-4, judge)
    assert len(iv.safe) == 2
    for (a, b), (ta, tb) in zip(iv.safe, truth):
        assert judge([a])[0] and judge([b])[0]            # ends judged safe
        assert ta <= a <= ta + 1e-4 and (tb - 1e-4 <= b <= tb)
    assert iv.safe[1][1] == 1.0


def test_nowhere_and_everywhere():
    assert find_intervals(0.0, 1.0, 11, 1e-3, lambda xs: np.zeros(len(xs), bool)).safe == []
    assert find_intervals(2.0, 3.0, 11, 1e-3, lambda xs: np.ones(len(xs), bool)).safe == [
        [2.0, 3.0]]


def test_interval_difference():
    from caster_bench.chart.map2d import _minus
    assert _minus([[0.2, 1.0]], [[0.5, 1.0]]) == [[0.2, 0.5]]
    assert _minus([[0.0, 1.0]], [[0.2, 0.3], [0.6, 0.7]]) == [[0.0, 0.2], [0.3, 0.6],
                                                              [0.7, 1.0]]
    assert _minus([[0.2, 0.4]], [[0.0, 1.0]]) == []
