"""The integrator's saturation test (``leaves_branch``, atan2-free) against eq. (3) itself.

The integrator follows one branch of the cornering force at a time (rolling F_C = K beta,
or sliding at +-F_Cmax) and asks at many points of every step whether the wheel has left
it. Here that answer is compared with |K beta| >= F_Cmax on the reference model's slip angle
(``reference_model.slip_ratio``, written from docs/model.md), over random states of all seven
cases and speeds across the validated range, plus states placed right at the threshold.
"""

import math

import numpy as np
import pytest

from caster_sim.physics.model import SAT_NEG, SAT_POS, SAT_ROLL, leaves_branch, pack
from caster_sim.physics.params import CasterParams

from tests.physics import reference_model as rm


def _expected(mode, ratio):
    if mode == SAT_ROLL:
        return abs(ratio) >= 1.0
    if mode == SAT_POS:
        return ratio < 1.0
    return ratio > -1.0


@pytest.mark.parametrize('case', range(1, 8))
def test_agrees_with_eq_3(case):
    rng = np.random.default_rng(case)
    p_ref = rm.case_params(case)
    packed = pack(CasterParams.from_case(case))
    seen = {True: 0, False: 0}
    for _ in range(3000):
        v = float(rng.uniform(0.05, 15.0))
        # slip angles of a few times the saturation angle F_Cmax / K (5.7e-4 rad)
        z = np.array([rng.normal(0, 1e-3), rng.normal(0, 0.05),
                      rng.normal(0, 3e-3 * v), rng.normal(0, 0.3)])
        ratio = rm.slip_ratio(p_ref, v, z)
        if abs(abs(ratio) - 1.0) < 1e-9:
            continue  # rounding decides exactly at the threshold
        for mode in (SAT_ROLL, SAT_POS, SAT_NEG):
            got = bool(leaves_branch(z, v, packed, mode))
            assert got == _expected(mode, ratio), (mode, z, v, ratio)
            seen[got] += 1
    assert min(seen.values()) > 1000  # both answers well represented


@pytest.mark.parametrize('side', [1.0 - 1e-6, 1.0 + 1e-6])
def test_at_the_threshold(side):
    """A state whose slip angle is within a millionth of saturation is classified right."""
    p_ref = rm.case_params(4)
    packed = pack(CasterParams.from_case(4))
    v = 2.0
    beta = side * p_ref['mu_S'] * p_ref['W'] / p_ref['K']
    # theta = 0, no yaw rate: the contact point moves at (v, y_A_dot) over the road, and
    # the slip angle is atan2(y_A_dot, sqrt(v^2 + eps_v^2)) (docs/model.md)
    z = np.array([0.0, 0.0, math.hypot(v, p_ref['eps_v']) * math.tan(beta), 0.0])
    ratio = rm.slip_ratio(p_ref, v, z)
    assert ratio == pytest.approx(side, rel=1e-9)
    assert bool(leaves_branch(z, v, packed, SAT_ROLL)) == (side > 1.0)
    assert bool(leaves_branch(z, v, packed, SAT_POS)) == (side < 1.0)
    assert bool(leaves_branch(z, v, packed, SAT_NEG)) is True
