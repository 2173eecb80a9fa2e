"""The limit cycles of caster_sim.physics.cycle do not move with its step size or tolerances.

At Table III's friction and at strong swivel friction (N_W = W, i.e. l_N = 1 m, and
mu_theta = 0.05), the stable cycle found with the default settings (steps of at most
H_MAX_CYCLE, the module's Newton and finite-difference tolerances) is found again with half
the step and with tolerances four times tighter (the Newton step tolerance only together
with the half step: at H_MAX_CYCLE the flights' own noise at strong friction is within a
factor four of it, and a tighter one leaves the search undecided, never with other
numbers). Verdict identical, amplitude and frequency within 0.1 %, the largest Floquet
multiplier within 0.002.
"""

from __future__ import annotations

import pytest

from caster_sim.physics import cycle
from caster_sim.physics.params import CasterParams

POINTS = [   # (case, speed [m/s], overrides)
    (4, 2.75, {}),
    (7, 6.5, {}),                       # 0.01 m/s above its fold: multiplier 0.99
    (1, 2.0, {'l_N': 1.0}),
    (4, 2.88, {'l_N': 1.0}),            # near its persistence speed
    (7, 15.0, {'l_N': 1.0}),
    (1, 2.0, {'mu_theta': 0.05}),
    (4, 3.0, {'mu_theta': 0.05}),
]


def _same_cycle(a, b):
    assert a.kind == b.kind == cycle.STABLE
    assert b.amplitude_mps2 == pytest.approx(a.amplitude_mps2, rel=1e-3)
    assert b.frequency_hz == pytest.approx(a.frequency_hz, rel=1e-3)
    assert b.floquet_max == pytest.approx(a.floquet_max, abs=2e-3)


@pytest.fixture(scope='module')
def default_cycles():
    return {(c, v, tuple(o.items())): cycle.find_cycle(CasterParams.from_case(c, **o), v)
            for c, v, o in POINTS}


@pytest.mark.parametrize('case, speed, overrides', POINTS)
def test_cycle_does_not_move_with_half_the_step(default_cycles, case, speed, overrides):
    params = CasterParams.from_case(case, **overrides)
    half = cycle.find_cycle(params, speed, h_max=cycle.H_MAX_CYCLE / 2)
    _same_cycle(default_cycles[(case, speed, tuple(overrides.items()))], half)


@pytest.mark.parametrize('name', ['FD_REL', 'SETTLED', 'RESIDUAL_TOL', 'STEP_TOL'])
@pytest.mark.parametrize('case, speed, overrides', POINTS)
def test_cycle_does_not_move_with_tighter_tolerances(default_cycles, monkeypatch, name, case,
                                                     speed, overrides):
    monkeypatch.setattr(cycle, name, getattr(cycle, name) / 4)
    h_max = cycle.H_MAX_CYCLE / 2 if name == 'STEP_TOL' else cycle.H_MAX_CYCLE
    tight = cycle.find_cycle(CasterParams.from_case(case, **overrides), speed, h_max=h_max)
    _same_cycle(default_cycles[(case, speed, tuple(overrides.items()))], tight)
