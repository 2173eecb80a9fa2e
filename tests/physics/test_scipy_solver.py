"""The benchmark's scipy solution of the compiled model against the independent reference.

``caster-bench perf`` measures the integrator's error against
``caster_sim.physics.scipy_solver`` (solve_ivp on the compiled right-hand side, one smooth
branch at a time). That solution must itself be right, at Table III's friction and at the
strongest friction of the range: here it is compared sample by sample with the reference
model (its own equations, BDF at rtol 1e-10) over the hit and the swings after it, where the
wheel rolls and slides and the swivel slips both ways or sticks.
"""

import numpy as np
import pytest

from caster_sim.physics.params import CasterParams
from caster_sim.physics.scipy_solver import solve_with_scipy
from caster_sim.physics.switched_ivp import SLIP_NEG, SLIP_POS, STICK

from tests.physics import reference_model as rm

DURATION_S = 0.9   # the hit at 0.5 s and about ten swings after it


@pytest.mark.parametrize('case,friction,phases', [
    (1, {}, {SLIP_POS, SLIP_NEG}),                           # shimmy grows: slips reverse
    (4, {'mu_theta': 0.05, 'l_N': 1.0}, {STICK}),            # sticks through the hit
    (7, {'mu_theta': 0.05}, {SLIP_POS, SLIP_NEG, STICK}),    # slips, sticks, breaks loose
])
def test_agrees_with_reference(case, friction, phases):
    speed = 1.5 * rm.reference_critical_speed(case)
    ref = rm.simulate_reference(rm.case_params(case, **friction), speed, DURATION_S)
    sol = solve_with_scipy(CasterParams.from_case(case, **friction), speed, DURATION_S,
                           rtol=1e-8, max_step=1e-3)
    np.testing.assert_array_equal(sol.t, ref['t'])
    assert set(ref['friction'][ref['t'] > 0.5]) == phases   # the branches this is about
    a_ref, th_ref = ref['a_lateral'], ref['z'][:, 1]
    assert np.abs(sol.a_lateral - a_ref).max() <= 1e-4 * np.abs(a_ref).max()
    assert np.abs(sol.theta - th_ref).max() <= 1e-4 * np.abs(th_ref).max() + 1e-12


def _swivel_model(moment, theta_ddot):
    """Return a model of the swivel alone: M_0 = moment(t), theta_dot_dot = theta_ddot(t, fric)."""
    from caster_sim.physics.switched_ivp import Model

    def rhs(t, z, sat, fric):
        return np.array([0.0, z[3], 0.0, 0.0 if fric == STICK else theta_ddot(t, fric)])

    return Model(rhs=rhs, slip_ratio=lambda t, z: 0.0,
                 moment_0=lambda t, z, sat: moment(t), coulomb=1.0)


def test_a_caster_at_rest_a_rounding_error_above_the_limit_sticks():
    """|M_0| a rounding error above mu_theta N_W at rest: it sticks (it slipped, rested, ...).

    M_0 falls from 1 + 1e-12 of the limit, so a slip would end at once; the next branch must
    be the stick, which then holds (M_0 stays below the breakaway limit) to the end.
    """
    from caster_sim.physics.switched_ivp import solve_switched
    model = _swivel_model(lambda t: 1.0 + 1e-12 - 1e-3 * t,
                          lambda t, fric: (1.0 + 1e-12 - 1e-3 * t) - (1.0 if fric == SLIP_POS
                                                                      else -1.0))
    t = np.linspace(0.01, 1.0, 100)
    sol = solve_switched(model, np.zeros(4), t, [0.0, 1.0], method='BDF', rtol=1e-10,
                         atol=1e-12)
    assert set(sol.fric) == {STICK}
    assert np.all(sol.z[:, 3] == 0.0)


def test_branches_that_switch_without_advancing_end_with_an_error():
    """A model whose slip runs against its own direction switches at one instant for ever.

    The solver must say so (RuntimeError naming the time), never loop.
    """
    from caster_sim.physics.switched_ivp import solve_switched
    model = _swivel_model(lambda t: 2.0, lambda t, fric: -1.0 if fric == SLIP_POS else 1.0)
    with pytest.raises(RuntimeError, match=r'switch at t=0\.0 s without advancing'):
        solve_switched(model, np.zeros(4), np.linspace(0.01, 1.0, 100), [0.0, 1.0],
                       method='BDF', atol=1e-9)
