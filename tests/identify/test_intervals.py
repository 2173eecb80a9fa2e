"""The calibration's intervals against residuals whose slopes are known.

A parameter the residual follows smoothly keeps its interval and raises no warning
however weakly it is determined; one that moves the residual only by rough numerical
noise is named.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_bench.identify.calibrate import DIFF_STEP, STEP_CHECK, Z95, intervals


def _jacobian(residual, step):
    return np.column_stack([(residual(step * e) - residual(-step * e)) / (2.0 * step)
                            for e in np.eye(2)])


def _intervals(residual):
    return intervals(_jacobian(residual, DIFF_STEP),
                     _jacobian(residual, STEP_CHECK * DIFF_STEP), 1.0, ['a', 'b'])


def test_a_weak_but_smooth_parameter_keeps_its_interval_without_warning():
    sd, warnings = _intervals(lambda x: np.array([x[0], 0.5 * x[0] + 0.01 * x[1],
                                                  0.01 * x[1]]))
    assert warnings == []
    # J = [[1, 0], [0.5, 0.01], [0, 0.01]]: var b = (J^T J)^-1_bb = 1.25 / (1.25 2e-4 - 0.005^2)
    assert sd[1] == pytest.approx(np.sqrt(1.25 / (1.25 * 2e-4 - 0.005 ** 2)), rel=1e-6)
    assert Z95 * sd[0] < 2.0


def test_a_parameter_seen_only_through_numerical_noise_is_named():
    # b moves the residual by a ripple of 1 % with a period near the fine step: the fine
    # difference quotient sees a slope of about 2.6, the wide one about 0.14
    def residual(x):
        return np.array([x[0], 0.5 * x[0], 0.01 * np.sin(300.0 * x[1])])

    sd, warnings = _intervals(residual)
    assert len(warnings) == 1 and warnings[0].startswith('b is not determined'), warnings
    fine = 1.0 / abs(0.01 * np.sin(300.0 * DIFF_STEP) / DIFF_STEP)
    assert sd[1] > 10.0 * fine      # the wider interval is the one reported
