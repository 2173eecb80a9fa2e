"""Limit cycles by shooting (caster_sim.physics.cycle) against long runs of simulate().

simulate() integrates the model straight through, without the Poincare section, the
Hermite crossings, the Newton iteration or the finite differences of the cycle module, at
its own default step: an independent path to the same periodic orbit.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_sim.physics import shimmy
from caster_sim.physics import cycle
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate


def test_cycle_of_case_4_at_2_75_is_the_end_of_a_60_s_run():
    params = CasterParams.from_case(4)
    c = cycle.find_cycle(params, 2.75)
    assert c.kind == cycle.STABLE
    traj = simulate(params, 2.75, 60.0)
    last = traj.t > traj.t[-1] - 1.0
    amplitude = shimmy.amplitude(traj.a_lateral[last])
    frequency = shimmy.dominant_frequency(traj.t[last], traj.a_lateral[last])
    assert c.amplitude_mps2 == pytest.approx(amplitude, rel=1e-3)
    assert c.frequency_hz == pytest.approx(frequency, rel=1e-3)
    assert 0.0 < c.floquet_max < 1.0


def test_no_cycle_where_a_long_run_from_a_developed_shimmy_decays():
    params = CasterParams.from_case(4)
    z0 = cycle.developed_shimmy(params, 1.7)
    traj = simulate(params, 1.7, 60.0, pulses=[], z0=z0)
    assert shimmy.amplitude(traj.a_lateral[:200]) > 100.0        # it was developed
    assert shimmy.amplitude(traj.a_lateral[traj.t > 59.0]) < cycle.REST_MPS2
    c = cycle.find_cycle(params, 1.7)
    assert c.kind == cycle.NONE
    assert c.amplitude_mps2 is None and 0.5 < c.decay_time_s < 60.0


def test_unstable_cycle_is_the_basin_boundary_of_straight_running():
    """Case 7 at 6.6 m/s (Table III): the unstable cycle bounds the basin of straight running.

    A stable cycle and stable straight running, the unstable cycle between them.
    simulate() from just inside it decays, from just outside it grows to the stable cycle.
    """
    params = CasterParams.from_case(7)
    stable = cycle.find_cycle(params, 6.6)
    assert stable.kind == cycle.STABLE
    u = cycle.unstable_cycle(params, stable)
    assert u is not None and u.kind == cycle.UNSTABLE
    assert u.floquet_max > 1.0
    assert 0.0 < u.amplitude_mps2 < stable.amplitude_mps2
    z = np.asarray(u.z_section)
    inside = simulate(params, 6.6, 80.0, pulses=[], z0=0.9 * z)
    outside = simulate(params, 6.6, 80.0, pulses=[], z0=1.1 * z)
    assert shimmy.amplitude(inside.a_lateral[inside.t > 79.0]) < cycle.REST_MPS2
    assert shimmy.amplitude(outside.a_lateral[outside.t > 79.0]) == pytest.approx(
        stable.amplitude_mps2, rel=0.01)


@pytest.mark.parametrize('case', [1, 7])
@pytest.mark.parametrize('speed', [0.05, 0.1, 0.3])
def test_no_persistent_shimmy_at_low_speeds_and_a_run_from_its_start_confirms_it(case, speed):
    """Far below the critical speed no shimmy persists, and a run from the verdict's start agrees.

    simulate() from the verdict's own start (an independent path: no section, no Newton)
    decays to rest, or leaves the neighbourhood of straight running where the verdict says
    'departed'.
    """
    params = CasterParams.from_case(case)
    c = cycle.find_cycle(params, speed)
    assert c.kind in cycle.NOT_PERSISTENT
    assert c.kind not in cycle.PERSISTENT
    traj = simulate(params, speed, 20.0, pulses=[], z0=np.asarray(c.z_start),
                    h_max=cycle.H_MAX_CYCLE)
    last = traj.t > 19.0
    if c.kind == cycle.NONE:
        assert shimmy.amplitude(traj.a_lateral[last]) < cycle.REST_MPS2
        assert c.decay_time_s < 19.0
    else:
        assert np.abs(traj.theta[last]).min() > cycle.NEAR_RAD
    # the start is a developed shimmy about straight running: slip angle within the bound
    assert np.arctan(c.z_start[2] / speed) <= cycle.START_SLIP_RAD + 1e-12


def test_an_orbit_that_leaves_straight_running_is_departed_not_persistent():
    """Case 1 at 0.1 m/s from the old start (y_A_dot = 1.03 m/s): departed, not persistent.

    From ten times the roller speed, the caster swings out towards -pi/2 and vibrates there;
    that is no shimmy about straight running. simulate() from the same start stays out
    beyond the bound.
    """
    params = CasterParams.from_case(1)
    z0 = np.array([0.0, 0.0, 1.0314, 0.0])
    c = cycle.find_cycle(params, 0.1, z0=z0)
    assert c.kind == cycle.DEPARTED and c.kind not in cycle.PERSISTENT
    assert c.theta_max_rad > cycle.NEAR_RAD
    traj = simulate(params, 0.1, 30.0, pulses=[], z0=z0, h_max=cycle.H_MAX_CYCLE)
    late = traj.t > 10.0
    assert np.abs(traj.theta[late]).min() > cycle.NEAR_RAD
    assert shimmy.amplitude(traj.a_lateral[traj.t > 29.0]) > 10.0   # it does vibrate there
