"""The offline model of the bench's loop: the continuous delay loop_delay_s + half a period.

The simulator's loop is digital: the command computed from the sample at t acts from
t + loop_delay_s, held for one control period P (caster_sim.ros.swivel_loop, driven here
by a controller that answers each sample, without DDS). Its continuous equivalent
(caster_sim.physics.actuator.digital_loop_equivalent) is ``simulate`` with the pure delay
loop_delay_s + P/2 in the compiled integrator (LOOP_DELAY), an independent implementation
of the loop. They must give the same verdict and, until a shimmy saturates, the same
response within the zero-order hold's difference: its staircase torque enters eq. (1)
directly, and its gain sinc(omega P / 2) differs from 1 by (omega P)^2 / 24, 0.09 % at
23 Hz. Measured, below the critical speed: 0.8 % of the peak over the 2 s after the hit;
with loop_delay_s alone (no half period) 3 % to 10 %, which the tolerance of 2 % rejects.
Above it the responses grow apart with the shimmy (a small difference of the growth rate),
so there the verdict and the first half second are compared.
"""

from __future__ import annotations

import numpy as np
import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.actuator import Actuator, DamperGains, digital_loop_equivalent
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import Simulator, simulate
from caster_sim.ros.swivel_loop import SwivelLoop

DT = 1e-3
GAINS = DamperGains(gain=0.01)
TOL = 0.02          # of the peak, over the first 2 s (module doc)


def bench_loop(speed: float, loop_delay_s: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(t, a_lateral) of the simulator's digital loop, its bookkeeping as sim_node runs it."""
    sim = Simulator(CasterParams.from_case(1), dt_out=DT)
    sim.schedule_pulse(HalfSinePulse())
    loop = SwivelLoop(Actuator(), 'free_running', 1000, 1000, 1.0, loop_delay_s)
    loop.sources(1, 0)
    loop.engage(0)
    t, a = [], []
    while len(t) < n:
        torques = loop.plan(1, 0.0)
        assert torques, 'the loop waits although every command came'
        traj, _ = loop.advance(sim, torques, speed, speed)
        stamp = int(round(traj.t[-1] * 1e9))
        loop.ran([stamp], 0.0)
        u = GAINS.command(0.0, float(traj.theta_dot[-1]))
        assert loop.offer(stamp, u, stamp, 1, 0.0) is None
        t.append(traj.t[-1])
        a.append(traj.a_lateral[-1])
    return np.array(t), np.array(a)


@pytest.mark.parametrize('loop_delay_s', (0.0, 0.003))
@pytest.mark.parametrize('speed', (0.8, 1.1))
def test_the_bench_loop_is_the_continuous_loop_with_the_equivalent_delay(speed, loop_delay_s):
    """Below the closed loop's critical speed (1.22 m/s): the same decay, sample by sample."""
    t, a = bench_loop(speed, loop_delay_s, 3000)
    equivalent = digital_loop_equivalent(Actuator(), loop_delay_s, DT)
    assert equivalent.delay_s == pytest.approx(loop_delay_s + DT / 2)
    ref = simulate(CasterParams.from_case(1), speed, duration=3.0, gains=GAINS,
                   actuator=equivalent)
    assert np.array_equal(np.rint(t * 1e9), np.rint(ref.t * 1e9))
    first = slice(0, 2500)                      # the hit at 0.5 s and 2 s after it
    peak = np.max(np.abs(ref.a_lateral[first]))
    assert np.max(np.abs(a[first] - ref.a_lateral[first])) <= TOL * peak
    got = shimmy.judge(t, a, 0.5)
    want = shimmy.judge(ref.t, ref.a_lateral, 0.5)
    assert got.shimmy is want.shimmy is False
    assert got.t_verdict == pytest.approx(want.t_verdict, abs=0.005)


def test_above_the_closed_loops_critical_speed_both_shimmy():
    """At 1.3 m/s both grow into shimmy: the same verdict, the same first half second."""
    t, a = bench_loop(1.3, 0.001, 11_000)
    ref = simulate(CasterParams.from_case(1), 1.3, duration=11.0, gains=GAINS,
                   actuator=digital_loop_equivalent(Actuator(), 0.001, DT))
    first = slice(0, 1000)
    peak = np.max(np.abs(ref.a_lateral[first]))
    assert np.max(np.abs(a[first] - ref.a_lateral[first])) <= TOL * peak
    assert shimmy.judge(t, a, 0.5).shimmy is shimmy.judge(ref.t, ref.a_lateral, 0.5).shimmy \
        is True


def test_the_equivalent_delay_has_the_offline_models_limit():
    with pytest.raises(ValueError, match='exceeds the 0.1 s'):
        digital_loop_equivalent(Actuator(delay_s=0.09), 0.02, DT)
    with pytest.raises(ValueError, match='loop_delay_s=0.06'):
        digital_loop_equivalent(Actuator(), 0.06, DT)
