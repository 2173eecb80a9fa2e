"""docs/reproduction.md claims only what plain runs show.

The speeds of the report's two case tables (both readings of the swivel Coulomb moment,
all seven cases) are read from the committed file and checked with plain simulate() runs,
without the chart, the cycle search or the report's code: the ten-second criterion
shimmies just above the occurrence speed and not a bracket below it; a developed shimmy
persists just above the persistence speed and decays two brackets below it; the standard
hit ends on a persistent shimmy just above the hit persistence speed and dies out a
bracket below it. The report's speeds are printed to 0.001 m/s and bracketed to 0.01 m/s.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.cycle import H_MAX_CYCLE, REST_MPS2, developed_shimmy
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

REPORT = Path(__file__).resolve().parents[2] / 'docs' / 'reproduction.md'
READINGS = {'l_N = 15 mm': {}, 'N_W = W': {'l_N': 1.0}}
PRINTED = 0.001     # the report prints speeds to this [m/s]
BRACKET = 0.01      # and brackets them to this
T_HIT = 0.5


def case_rows(reading: str) -> dict[int, dict]:
    """{case: {column header: cell}} of the report's table '### Reading <reading>'."""
    text = REPORT.read_text()
    table = text.split(f'### Reading {reading}\n', 1)[1].strip().split('\n\n', 1)[0]
    lines = [ln.strip().strip('|').split(' | ') for ln in table.splitlines()]
    head = [h.strip() for h in lines[0]]
    return {int(r[0]): dict(zip(head, (c.strip() for c in r))) for r in lines[2:]}


def speed(cell: str) -> float | None:
    m = re.fullmatch(r'\d+\.\d{3}', cell)
    return float(cell) if m else None


def late(traj) -> float:
    return shimmy.amplitude(traj.a_lateral[traj.t > traj.t[-1] - 1.0])


def hit_run(params, v, duration):
    return simulate(params, v, duration, pulses=[HalfSinePulse(t_start=T_HIT)],
                    h_max=H_MAX_CYCLE)


def developed_run(params, v, duration):
    return simulate(params, v, duration, pulses=[], z0=developed_shimmy(params, v),
                    h_max=H_MAX_CYCLE)


def ten_seconds(params, v) -> bool:
    tr = simulate(params, v, 12.0)
    return shimmy.judge(tr.t, tr.a_lateral, T_HIT).shimmy


CASES = [(name, case) for name in READINGS for case in range(1, 8)]


def test_the_report_has_both_readings_and_all_seven_cases():
    for name in READINGS:
        assert sorted(case_rows(name)) == list(range(1, 8))


@pytest.mark.parametrize('reading, case', CASES)
def test_occurrence_speed_of_the_report(reading, case):
    row = case_rows(reading)[case]
    v = speed(row['occurrence speed [m/s]'])
    if v is None:
        assert row['occurrence speed [m/s]'] == 'none up to 15'
        return
    params = CasterParams.from_case(case, **READINGS[reading])
    assert ten_seconds(params, v + PRINTED)
    assert not ten_seconds(params, v - BRACKET - PRINTED)


@pytest.mark.parametrize('reading, case', CASES)
def test_persistence_speed_of_the_report(reading, case):
    v = speed(case_rows(reading)[case]['persistence speed [m/s]'])
    assert v is not None
    params = CasterParams.from_case(case, **READINGS[reading])
    assert late(developed_run(params, min(v + PRINTED, 15.0), 120.0)) > 10.0
    # Just below a fold the decay passes the ghost of the cycle and can take minutes.
    assert late(developed_run(params, v - 2 * BRACKET - PRINTED, 300.0)) < REST_MPS2


@pytest.mark.parametrize('reading, case', CASES)
def test_hit_persistence_speed_and_band_of_the_report(reading, case):
    row = case_rows(reading)[case]
    v = speed(row['hit persistence speed [m/s]'])
    v_p = speed(row['persistence speed [m/s]'])
    if v is None:
        assert row['hit persistence speed [m/s]'] == 'none up to 15'
        assert row['bistable band'].startswith(f'from {v_p:.3f} m/s up')
        return
    params = CasterParams.from_case(case, **READINGS[reading])
    assert late(hit_run(params, v + PRINTED, 300.0)) > 10.0
    assert late(hit_run(params, v - BRACKET - PRINTED, 300.0)) < REST_MPS2
    assert row['bistable band'].startswith(f'{v_p:.3f} to {v:.3f} m/s')
