"""No finite input hangs the integrator; what it cannot follow ends diverged, with the reason.

A single torque of 1e4 to 1e8 N m once spun the swivel up to 1e7 rad/s and the integrator
took steps of nanoseconds inside compiled code without the GIL: sim_node answered nothing,
not even SIGINT. The integrator now works against a budget (integrator.WORK_PER_STEP per
largest step, WORK_DEBT behind at most); the model's torque range (actuator.TORQUE_SPEC)
refuses such a torque before it gets there. Every call below runs in a watchdog thread
(the compiled code releases the GIL), so a hang fails the test instead of stalling it.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import threading

import numpy as np
import pytest

from caster_sim.physics import integrator
from caster_sim.physics.actuator import DELAY_MIN_S, Actuator, DamperGains
from caster_sim.physics.inputs import HalfSinePulse, Profile
from caster_sim.physics.model import pack
from caster_sim.physics.params import CasterParams, ParameterError
from caster_sim.physics.simulate import (SimulationDiverged, Simulator, _run, loop_vector,
                                         simulate)

WATCHDOG_S = 60.0   # a call that has not returned by then hangs (they take milliseconds)


@pytest.fixture(autouse=True, scope='module')
def compiled():
    """Load (or compile, about 90 s after an edit) the integrator outside the watchdog."""
    Simulator(CasterParams()).advance(1, 0.7)


def returns(fn, *args, **kwargs):
    """Call ``fn`` in a thread; its result, or AssertionError if it does not return."""
    out = {}

    def target():
        try:
            out['value'] = fn(*args, **kwargs)
        except BaseException as e:   # handed to the test
            out['error'] = e
    th = threading.Thread(target=target, daemon=True)
    th.start()
    th.join(WATCHDOG_S)
    assert not th.is_alive(), f'{fn.__name__}{args} did not return within {WATCHDOG_S} s'
    if 'error' in out:
        raise out['error']
    return out['value']


def raw_run(params, torque, speed=0.7, seconds=1.0, pulses=(), ctl=None, h_max=2e-3):
    """Run the integrator itself, without the torque range check of Simulator and simulate."""
    n = int(round(seconds / 1e-3))
    ctl = loop_vector(None, None) if ctl is None else ctl
    return _run(pack(params), np.zeros(4), 0.0, 1e-3, n, h_max, Profile.constant(speed),
                Profile.constant(torque), list(pulses), ctl)


# -- the torque range: refused before the integrator -----------------------------------------

@pytest.mark.parametrize('torque', (1e4, 1e6, 1e8, 1e300, -1e4, -1000.0001, math.nan, math.inf))
def test_a_torque_outside_the_model_range_is_refused_naming_value_and_limit(torque):
    sim = Simulator(CasterParams())
    with pytest.raises(ParameterError, match=r'torque=.*\[-1000, 1000\] N\*m'):
        sim.torque = torque
    assert sim.torque == 0.0, 'a refused torque was kept'
    with pytest.raises(ParameterError, match=r'torque=.*\[-1000, 1000\] N\*m'):
        simulate(CasterParams(), 0.7, duration=0.1, torque=torque)


def test_the_largest_torque_in_range_is_followed_to_its_steady_spin():
    """1e3 N m spins the swivel up to about T / c_A (7e4 rad/s): followed, not cut off."""
    sim = Simulator(CasterParams())
    sim.torque = 1000.0
    traj = returns(sim.advance, 3000, 0.7)
    assert sim.failure is None and len(traj) == 3000
    assert traj.theta_dot[-1] == pytest.approx(1000.0 / CasterParams().c_A, rel=0.1)


# -- the integrator itself: bounded work on any finite input --------------------------------

@pytest.mark.parametrize('torque', (1e4, 1e6, 1e8, 1e300, -1e6))
def test_the_torques_that_hung_the_simulator_end_at_once(torque):
    """The issue's torques, given to the integrator directly: it stops within its budget."""
    traj, k, stats = returns(raw_run, CasterParams(), torque, seconds=10.0)
    assert k < 10000
    assert stats[integrator.S_STOP] != integrator.STOP_DONE
    assert stats[integrator.S_DEBT] <= integrator.WORK_DEBT + 1


@pytest.mark.parametrize('reason, make', (
    ('faster than the model can follow',   # no swivel damping, the largest torque
     lambda: simulate(CasterParams(c_A=0.0), 0.7, duration=10.0, torque=1000.0)),
    ('singular or not finite', lambda: simulate(   # an unstable delayed damper
        CasterParams(), 0.7, duration=10.0, gains=DamperGains(gain=100.0),
        actuator=Actuator(delay_s=0.1))),
    ('faster than the model can follow', lambda: simulate(   # an unstable lagged damper
        CasterParams(), 0.7, duration=10.0, gains=DamperGains(gain=1.0, yaw_gain=1000.0),
        actuator=Actuator(bandwidth_hz=1.0))),
))
def test_a_run_the_integrator_cannot_follow_ends_diverged_with_the_reason(reason, make):
    with pytest.raises(SimulationDiverged, match=reason) as e:
        returns(make)
    assert re.search(r'stopped at t=\S+ s: .* \(last good sample: t=\S+ s, theta_dot=',
                     str(e.value)), str(e.value)


def test_the_simulator_diverges_with_the_reason_and_a_reset_goes_on():
    sim = Simulator(CasterParams(c_A=0.0))
    sim.torque = -1000.0
    while sim.failure is None and sim.t < 10.0:
        returns(sim.advance, 10, 0.7)
    assert sim.failure and 'faster than the model can follow' in sim.failure
    with pytest.raises(SimulationDiverged, match='faster than the model'):
        sim.advance(10, 0.7)
    sim.reset()
    sim.torque = 0.0
    assert len(returns(sim.advance, 100, 0.7)) == 100 and sim.failure is None


@pytest.mark.parametrize('label, params, speed, pulses, h_max', (
    ('lightest caster, fastest roller', CasterParams(m_C=1e-6), 15.0, [HalfSinePulse()], 2e-3),
    ('lightest caster, stiffest tyre', CasterParams(m_C=1e-6, K=1e9), 15.0,
     [HalfSinePulse()], 2e-3),
    ('lightest caster, hardest hit', CasterParams(m_C=1e-6), 15.0,
     [HalfSinePulse(0.5, 0.01, 1e4)], 2e-3),
    ('heaviest swivel friction, slowest roller', CasterParams(W=5000.0, mu_theta=1.0,
                                                              l_N=10.0), 0.05,
     [HalfSinePulse(0.5, 1.0, -1e4)], 2e-3),
    ('sharpest rolling friction', CasterParams(eps_v=1e-6), 0.05, [HalfSinePulse()], 2e-3),
    ('a thousand hardest hits', CasterParams(), 0.7,
     [HalfSinePulse(0.5 + 1e-3 * i, 1e-3, 1e4) for i in range(1000)], 2e-3),
    ('finest steps', CasterParams(), 0.7, [HalfSinePulse()], 1e-5),
))
def test_the_hardest_valid_runs_stay_far_inside_the_work_budget(
        label, params, speed, pulses, h_max):
    """Extremes the tool accepts are integrated to the end, at a third of the budget at most.

    The work of a pass (a step, a rejected step, a branch switch) against the budget's
    allowance per largest step; the budget must never cut a valid run short.
    """
    seconds = 1.0 if h_max >= 1e-3 else 0.05
    traj, k, stats = returns(raw_run, params, 0.0, speed=speed, seconds=seconds,
                             pulses=pulses, h_max=h_max)
    assert stats[integrator.S_STOP] == integrator.STOP_DONE and k == len(traj), label
    passes = stats[0] + stats[4] + stats[5]
    per_step = passes / (seconds / h_max + 2 * len(pulses))
    assert per_step < integrator.WORK_PER_STEP / 3, (label, per_step)


def test_a_delay_shorter_than_the_shortest_modelled_is_refused():
    """1e-9 s would take 1e9 steps per simulated second (steps no longer than the delay)."""
    for bad in (1e-9, 1e-300, DELAY_MIN_S / 2):
        want = rf'delay_s={bad!r} s is shorter than .* 1e-05 s \(0 for none\)'
        with pytest.raises(ParameterError, match=want):
            Actuator(delay_s=bad)
    assert Actuator(delay_s=0.0).delay_s == 0.0
    traj = returns(simulate, CasterParams(), 0.7, duration=0.2, gains=DamperGains(gain=0.01),
                   actuator=Actuator(delay_s=DELAY_MIN_S))
    assert len(traj) == 200


def test_the_module_imports_with_numba_switched_off():
    """NUMBA_DISABLE_JIT=1 (for debugging the model in Python) once failed at import."""
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    r = subprocess.run([sys.executable, '-c', 'import caster_sim.physics.simulate'],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def _rig_extremes():
    from caster_sim.physics.swivel_rig import ALL_SPECS
    rows = [(name, 1e-9 if spec.low_open else spec.low) for name, spec in ALL_SPECS.items()]
    rows += [(name, spec.high) for name, spec in ALL_SPECS.items()]
    return rows + [('all at once', None)]


@pytest.mark.parametrize('name, value', _rig_extremes())
def test_the_swivel_rig_runs_at_every_extreme_parameter(name, value):
    """The rig's own integrator (event location at each reversal) ends every call."""
    from caster_sim.physics.swivel_rig import RigParams, RigSimulator
    params = RigParams().replace(**({name: value} if value is not None else dict(
        m_P=1e-9, I_P=0.0, l_P=5.0, mu_theta=1.0, l_N=10.0, W=5000.0, c_A=0.0)))
    sim = RigSimulator(params)
    sim.release()
    for _ in range(20):
        traj = returns(sim.advance, sim.t + np.arange(1, 501) * 1e-3)
        assert np.all(np.isfinite(traj.accel)), (name, value)
