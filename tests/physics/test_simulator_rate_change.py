"""The stepping Simulator keeps its state, pulses and torque when its output rate changes.

The node changes ``imu_rate_hz`` at run time by setting ``Simulator.dt_out``; a pulse in
progress at that moment must go on acting as it would have. The reference is one offline
``simulate`` run at the fine rate, read at the coarse samples' times.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams, ParameterError
from caster_sim.physics.simulate import H_MAX_DEFAULT, Simulator, simulate

V = 2.5


# Other output grids step the integrator differently: the runs differ by its error, which
# falls with the step (1e-4 of the peak at the default h_max, 1e-5 at a quarter of it); a
# lost or cut pulse is off by tens of per cent.
@pytest.mark.parametrize('h_max, tol', [(H_MAX_DEFAULT, 2e-4), (H_MAX_DEFAULT / 4, 2e-5)])
@pytest.mark.parametrize('fine, coarse', [(1.0e-3, 2.0e-3), (1.0e-3, 1.0e-1),
                                          (1.0e-4, 1.0e-3)])
def test_a_rate_change_in_the_middle_of_a_pulse_leaves_the_motion_unchanged(
        fine, coarse, h_max, tol):
    params = CasterParams.from_case(1)
    pulse = HalfSinePulse(t_start=0.1, duration=0.05, peak=20.0)
    sim = Simulator(params, dt_out=fine, h_max=h_max)
    sim.schedule_pulse(pulse)
    n1 = int(round(0.12 / fine))                  # stop 20 ms into the pulse
    first = sim.advance(n1, V)
    sim.dt_out = coarse
    assert sim.pending_pulses == (pulse,) and sim.t == pytest.approx(0.12)
    n2 = int(round(0.5 / coarse))
    second = sim.advance(n2, V)
    ref = simulate(params, V, 0.12 + 0.5, pulses=[pulse], dt_out=fine, h_max=h_max)
    idx = np.rint(second.t / fine).astype(int) - 1
    assert np.allclose(ref.t[idx], second.t, atol=1e-12)
    for name in ('theta', 'y_A', 'y_A_ddot'):
        got, want = getattr(second, name), getattr(ref, name)
        peak = np.abs(want).max()
        assert np.abs(got - want[idx]).max() <= tol * peak, name
        assert np.abs(getattr(first, name) - want[:n1]).max() <= tol * peak, name
    assert not sim.pending_pulses                 # over, and dropped


def test_a_bad_output_interval_is_refused_and_nothing_changes():
    sim = Simulator(CasterParams.from_case(1), dt_out=1.0e-3)
    for bad in (0.0, -1.0e-3, float('nan')):
        with pytest.raises(ParameterError, match='dt_out'):
            sim.dt_out = bad
    assert sim.dt_out == 1.0e-3
