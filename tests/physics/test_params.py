"""Parameters: the paper's values, and rejection of bad ones with a clear message.

A bad value must raise ``ParameterError`` whose message names the parameter, the value
and the allowed range or limit. The paper's values are checked against the reference's
own copy of Tables I to III (typed in again in ``reference_model.py``).
"""

import importlib
import math

import numpy as np
import pytest

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import SPECS, TABLE_II, CasterParams, ParameterError, check_speed
from caster_sim.physics.simulate import simulate

from tests.physics import reference_model as rm


def _raises(fn, *needles):
    """Assert fn() raises ParameterError whose message contains every needle; return it.

    A needle is a string, or a tuple of alternatives.
    """
    with pytest.raises(ParameterError) as info:
        fn()
    msg = str(info.value)
    for needle in needles:
        options = needle if isinstance(needle, tuple) else (needle,)
        assert any(o.lower() in msg.lower() for o in options), \
            f'message {msg!r} does not name {options}'
    return msg


# ---- the paper's values -----------------------------------------------------------------

def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


def test_defaults_are_tables_I_and_III_and_case_1():
    p = CasterParams()
    for name, value in rm.PAPER_DEFAULTS.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-12), name
    e, r_a, I_C = rm.PAPER_TABLE_II[1]
    assert (p.eccentric_length, p.r_a, p.I_C) == pytest.approx((e, r_a, I_C), rel=1e-12)


@pytest.mark.parametrize('case', range(1, 8))
def test_presets_are_table_II(case):
    e, r_a, I_C = rm.PAPER_TABLE_II[case]
    p = CasterParams.from_case(case)
    assert (p.eccentric_length, p.r_a, p.I_C) == pytest.approx((e, r_a, I_C), rel=1e-12)
    assert TABLE_II[case] == pytest.approx((e, r_a, I_C), rel=1e-12)
    assert p.m_C == pytest.approx(0.709)  # the paper moves the pivot, not the mass
    assert p.case == case
    # derived quantities (eqs. (1), (3), docs/model.md's N_W = W l_N)
    assert p.r_p == pytest.approx(e - r_a, rel=1e-12)
    assert p.F_Cmax == pytest.approx(0.34 * 57.7, rel=1e-12)
    assert p.N_W == pytest.approx(57.7 * 0.015, rel=1e-12)


def test_overrides_and_replace():
    p = CasterParams.from_case(4, c_A=0.02)
    assert p.c_A == 0.02 and p.r_a == pytest.approx(rm.PAPER_TABLE_II[4][1])
    q = p.replace(K=30000.0)
    assert q.K == 30000.0 and p.K == 34400.0  # a copy; the original is unchanged
    assert q.as_dict().keys() == SPECS.keys()
    assert CasterParams(r_a=0.0).r_a == 0.0  # C on the swivel axis is allowed (0 <= r_a)


def test_every_parameter_has_a_spec_with_unit_and_range():
    fields = set(CasterParams().as_dict())
    assert fields == set(SPECS)
    for name, spec in SPECS.items():
        assert spec.unit and spec.low < spec.high, name
        default = getattr(CasterParams(), name)
        assert spec.low <= default <= spec.high, name


# ---- bad values ---------------------------------------------------------------------------

@pytest.mark.parametrize('value', [-0.709, -1e-9, 0.0])
def test_mass_not_positive(value):
    _raises(lambda: CasterParams(m_C=value), 'm_C', (f'{value:g}', repr(value)), '0', '100')


@pytest.mark.parametrize('name', ['m_C', 'I_C', 'K', 'K_Ay', 'W', 'c_A', 'mu_theta'])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_not_finite(name, value):
    spec = SPECS[name]
    _raises(lambda: CasterParams(**{name: value}), name, ('nan', 'inf'),
            f'{spec.low:g}', f'{spec.high:g}')


def test_not_a_number():
    _raises(lambda: CasterParams(W='heavy'), 'W', 'heavy')


@pytest.mark.parametrize('r_a', [0.02, 0.0200001, 0.03])
def test_r_a_not_inside_the_eccentric_length(r_a):
    # case 1: eccentric length 0.02 m; r_a must be < it
    _raises(lambda: CasterParams.from_case(1, r_a=r_a), 'r_a', f'{r_a:g}', '0.02',
            'eccentric')


def test_eccentric_length_shortened_below_r_a():
    _raises(lambda: CasterParams(eccentric_length=0.003), 'r_a', '0.00371', '0.003')


def test_r_a_negative():
    _raises(lambda: CasterParams(r_a=-0.001), 'r_a', '-0.001', '0', '0.5')


def test_replace_rejects_unknown_names_and_bad_values():
    p = CasterParams()
    msg = _raises(lambda: p.replace(mass=1.0), 'mass')
    assert 'm_C' in msg  # and says what the known names are
    _raises(lambda: p.replace(m_C=-2.0), 'm_C', '-2', '0', '100')
    _raises(lambda: CasterParams.from_case(3, trail=0.03), 'trail')


@pytest.mark.parametrize('case', [0, 8, -1, 'x', 1.5, None])
def test_unknown_case(case):
    _raises(lambda: CasterParams.from_case(case), 'case', (repr(case), str(case)), '1', '7')


@pytest.mark.parametrize('value', [-1.0, -0.05, 15.5])
def test_simulate_speed_out_of_range(value):
    _raises(lambda: simulate(CasterParams(), value, duration=0.01), 'speed', f'{value:g}',
            '15')


def test_simulate_speed_nan():
    _raises(lambda: simulate(CasterParams(), math.nan, duration=0.01), 'speed', 'nan', '15')


def test_simulate_speed_profile_going_negative():
    _raises(lambda: simulate(CasterParams(), ((0.0, 1.0), (1.0, -0.5)), duration=0.01),
            'speed', '-0.5', '15')


def test_check_speed():
    assert check_speed(0.05) == 0.05 and check_speed(15.0) == 15.0
    for value in (0.049, -1.0, 15.01, math.nan):
        _raises(lambda: check_speed(value), 'speed', (f'{value:g}', 'nan'), '0.05', '15')


def test_simulate_other_arguments():
    p = CasterParams()
    _raises(lambda: simulate(p, 1.0, duration=-1.0), 'duration', '-1')
    _raises(lambda: simulate(p, 1.0, dt_out=0.0), 'dt_out', '0')
    _raises(lambda: simulate(p, 1.0, h_max=math.nan), 'h_max', 'nan')
    _raises(lambda: HalfSinePulse(duration=0.0), 'duration', '0')
    _raises(lambda: HalfSinePulse(peak=math.nan), 'peak', 'nan')


def test_simulate_initial_state_not_finite():
    """Like Simulator.reset: a non-finite z0 is a bad argument, not a diverged run."""
    _raises(lambda: simulate(CasterParams(), 1.0, duration=0.01, z0=[0.0, 0.0, 0.0, math.nan]),
            'nan')


def test_valid_edges_run():
    p = CasterParams()
    for v in (0.05, 15.0):
        tr = simulate(p, v, duration=0.01)
        assert len(tr) == 10 and np.all(np.isfinite(tr.a_lateral))


# ---- eq. (5): the fork stiffness -------------------------------------------------------------

def _fork():
    # not importorskip: eq. (5) is part of the physics core, a missing module is a failure
    return importlib.import_module('caster_sim.physics.fork')


def test_fork_equation_5_and_textbook_values():
    fork = _fork()
    g = fork.ForkGeometry()
    assert 1.0 / g.K_Ay == pytest.approx(1.0 / g.K_A_P1 + 1.0 / g.K_P1_P3, rel=1e-12)
    # hand-computed from the documented default section (steel, arm 30 x 4 mm twisted,
    # two legs 25 x 4 mm bent, H = 150 mm, e = 20 mm), Roark's rectangle torsion constant
    b, t = 0.030, 0.004
    J = b * t**3 * (1 / 3 - 0.21 * (t / b) * (1 - t**4 / (12 * b**4)))
    k_arm = 79.3e9 * J / (0.020 * 0.150**2)
    k_legs = 2 * 3 * 206e9 * (0.025 * 0.004**3 / 12) / 0.150**3
    assert g.K_A_P1 == pytest.approx(k_arm, rel=1e-9)
    assert g.K_P1_P3 == pytest.approx(k_legs, rel=1e-9)
    # the paper: the eq. (5) estimate is "a little larger" than the measured 32,400 N/m
    assert 32400.0 < g.K_Ay < 1.1 * 32400.0


def test_fork_stiffness_falls_with_height_and_trail():
    fork = _fork()
    k_h = [fork.ForkGeometry(height=h).K_Ay for h in (0.13, 0.14, 0.15, 0.16)]
    k_e = [fork.ForkGeometry(eccentric_length=e).K_Ay for e, _, _ in TABLE_II.values()]
    assert np.all(np.diff(k_h) < 0) and np.all(np.diff(k_e) < 0)


def test_fork_rejects_bad_geometry():
    fork = _fork()
    _raises(lambda: fork.ForkGeometry(height=-0.15), 'height', '-0.15')
    _raises(lambda: fork.ForkGeometry(E=math.nan), 'E', 'nan')
    _raises(lambda: fork.ForkGeometry(n_legs=3), 'n_legs', '3', '2')
    with pytest.raises(ValueError):  # 1.5 legs is not a fork (must not be truncated to 1)
        fork.ForkGeometry(n_legs=1.5)
