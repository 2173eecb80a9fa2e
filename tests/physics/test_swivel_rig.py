"""The swivel pendulum rig (docs/model.md) against an independent event-driven reference.

"The swivel pendulum rig" against tests/physics/reference_rig.py: the motion, the exact
stop inside the friction band, the accelerometer reading, convergence in h_max.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from caster_sim.physics.params import ParameterError
from caster_sim.physics.swivel_rig import RigParams, RigSimulator, simulate_rig
from tests.physics.reference_rig import (G, RIG_DEFAULTS, free_swing, sensor_axes,
                                         sensor_position)

CASES = [
    {},                                               # Table III friction
    {'c_A': 0.0095, 'mu_theta': 0.0021},              # the identification round trip's
    {'c_A': 0.0, 'mu_theta': 0.01, 'release_angle': 0.2},   # Coulomb only: a few swings
    {'c_A': 0.05, 'mu_theta': 0.0, 'release_angle': 1.2},   # viscous only, large angle
]


@pytest.mark.parametrize('over', CASES)
def test_motion_and_stop_match_the_reference(over):
    p = dict(RIG_DEFAULTS, **over)
    t_rel, dur = 0.25, 15.0
    events, sample = free_swing(p, t_rel, dur)
    traj = simulate_rig(RigParams(**p), dur, t_release=t_rel)
    after = traj.t > t_rel
    ref = np.array([sample(t) for t in traj.t[after][::7]])
    assert np.abs(traj.phi[after][::7] - ref[:, 0]).max() < 2e-9
    assert np.abs(traj.phi_dot[after][::7] - ref[:, 1]).max() < 2e-8
    assert np.all(traj.phi[~after] == p['release_angle'])     # held until the release
    sim = RigSimulator(RigParams(**p))
    sim.release(t_rel)
    sim.advance(traj.t[after])
    if p['mu_theta'] > 0:
        # it stops for good, at the reference's time and angle, inside the friction band
        t_stop, phi_stop = events[-1]
        assert sim.t_rest == pytest.approx(t_stop, abs=1e-9)
        assert sim.phi == pytest.approx(phi_stop, abs=1e-10)
        assert sim.turns == len(events)
        band = p['mu_theta'] * p['W'] * p['l_N'] / (p['m_P'] * G * p['l_P'])
        assert abs(math.sin(sim.phi)) <= band
        assert np.all(traj.phi[traj.t > t_stop] == sim.phi)
        assert not traj.moving[traj.t > t_stop].any()
    else:
        assert sim.t_rest is None      # no Coulomb friction: it never stops


def test_converged_in_the_step_size():
    p = RigParams(c_A=0.0095, mu_theta=0.0021)
    runs = [simulate_rig(p, 10.0, h_max=h) for h in (1e-3, 2.5e-4, 5e-5)]
    # RK4: 4th order; the two finest agree far below what identification resolves
    assert np.abs(runs[1].phi - runs[2].phi).max() < 1e-9
    assert np.abs(runs[1].accel - runs[2].accel).max() < 1e-6
    sims = []
    for h in (1e-3, 2.5e-4, 5e-5):
        s = RigSimulator(p, h_max=h)
        s.release(0.0)
        s.advance(np.arange(1, 10001) * 1e-3)
        sims.append(s)
    assert abs(sims[1].t_rest - sims[2].t_rest) < 1e-9
    assert sims[0].turns == sims[1].turns == sims[2].turns


def test_release_inside_the_friction_band_does_not_move():
    p = RigParams(release_angle=0.001)           # band: 1.5 mrad with the defaults
    traj = simulate_rig(p, 2.0, t_release=0.5)
    assert np.all(traj.phi == 0.001) and not traj.moving.any()


def test_accelerometer_reads_the_specific_force_in_its_frame():
    """(R2) against the second difference of the sensor's position (reference motion)."""
    p = dict(RIG_DEFAULTS, release_angle=0.9)
    _, sample = free_swing(p, 0.0, 3.0)
    traj = simulate_rig(RigParams(**p), 3.0)
    h = 1e-4
    for k in (3, 150, 400, 1234, 2500):
        t = traj.t[k]
        pos = [sensor_position(sample(t + d)[0], p['r_s']) for d in (-h, 0.0, h)]
        acc = (pos[0] - 2 * pos[1] + pos[2]) / h ** 2
        f_rig = acc - np.array([0.0, 0.0, -G])            # gravity is (0, 0, -g)
        f_sensor = sensor_axes(traj.phi[k]) @ f_rig
        np.testing.assert_allclose(traj.accel[k], f_sensor, atol=2e-5)
    held = simulate_rig(RigParams(**p), 0.1, t_release=1.0).accel[0]
    np.testing.assert_allclose(held, [-G * math.sin(0.9), 0.0, G * math.cos(0.9)],
                               rtol=1e-12)     # REP-145: at rest it reads +g upwards


@pytest.mark.parametrize('name,value', [('m_P', 0.0), ('r_s', -0.1), ('c_A', math.nan),
                                        ('release_angle', 3.5), ('mu_theta', 2.0)])
def test_bad_parameter_names_value_and_limit(name, value):
    with pytest.raises(ParameterError, match=f'{name}=.* (is outside|is not finite)'):
        RigParams(**{name: value})


def test_sample_times_of_any_spacing():
    """Outputs a hair after the current time, or far apart, cost one step or many."""
    sim = RigSimulator(RigParams())
    sim.release(0.494)
    traj = sim.advance(np.array([0.494 + 5e-17, 0.495, 0.75]))
    ref = RigSimulator(RigParams())
    ref.release(0.494)
    np.testing.assert_allclose(traj.phi[1:], ref.advance(np.array([0.495, 0.75])).phi,
                               rtol=0, atol=1e-12)
    assert traj.phi[0] == pytest.approx(0.35, abs=1e-12)
