"""The chart's numbers against the physics API used directly (simulate + judge, stability).

* Occurrence speed of Table II cases 1 and 7: the chart (coarse grid + bisection) agrees
  with a direct scan done here, speed by speed with ``simulate()`` and ``judge()``.
* Every grid verdict of the chart is the verdict of a plain 12 s ``simulate()`` +
  ``judge()`` (this covers the points decided early, after a short look).
* The linear critical speed column is ``stability.critical_speed``, exactly.
* The persistence speed is where a long plain run from a developed shimmy stops decaying:
  just below it such a run decays to rest, just above it it keeps the cycle's amplitude.
* The bistable band, from the cycle (a stable cycle, and straight running that survives the
  standard hit however long the hit's vibration lasts), against long plain runs for every
  case: inside it the hit dies out and a developed shimmy persists, at its top the hit ends
  on the cycle. Case 7's ten-second shimmy at the occurrence speed is a slow decay inside
  the band.
"""

from __future__ import annotations

import math

import pytest

from caster_sim.physics import shimmy
from caster_sim.physics.cycle import H_MAX_CYCLE, REST_MPS2, developed_shimmy
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
from caster_sim.physics.stability import critical_speed
from caster_sim.physics.shimmy import judge

from tests.chart.conftest import RESOLUTION, SPEEDS

T_HIT = 0.5


def shimmies(params, v, peak=20.0) -> bool:
    tr = simulate(params, v, 12.0, pulses=[HalfSinePulse(t_start=T_HIT, peak=peak)])
    verdict = judge(tr.t, tr.a_lateral, T_HIT)
    assert verdict is not None
    return verdict.shimmy


def direct_scan(params, step):
    """First grid speed with shimmy, then a linear scan upwards from the one before."""
    coarse = [shimmies(params, v) for v in SPEEDS]
    i = coarse.index(True)
    assert i > 0, 'the test grid must start below the occurrence speed'
    v = SPEEDS[i - 1]
    last_without = v
    while True:
        v = round(v + step, 10)
        if v >= SPEEDS[i] or shimmies(params, v):
            return coarse, last_without, min(v, SPEEDS[i])
        last_without = v


@pytest.mark.parametrize('design, case', [(0, 1), (1, 7)])
def test_occurrence_speed_agrees_with_a_direct_scan(chart_1_7, design, case):
    params = CasterParams.from_case(case)
    coarse, without, first = direct_scan(params, RESOLUTION)
    row = chart_1_7.designs[design]
    assert row['case'] == case
    # The grid verdicts, one by one, are those of simulate() + judge().
    assert [r['shimmy'] for r in chart_1_7.points[design]] == coarse
    v_occ, below = row['occurrence_speed_mps'], row['no_shimmy_below_mps']
    assert v_occ - below <= RESOLUTION * (1 + 1e-9)
    # Both brackets hold the same onset: they overlap, so the speeds agree to 2 steps.
    assert below < first and without < v_occ, (below, v_occ, without, first)
    assert abs(v_occ - first) <= 2 * RESOLUTION
    # And the chart's own bracket ends, checked directly.
    assert shimmies(params, v_occ) and not shimmies(params, below)


def test_occurrence_speeds_are_where_the_paper_puts_them(chart_1_7):
    """Near the linear critical speed (0.69 and 6.45 m/s) and above it (friction)."""
    r1, r7 = chart_1_7.designs
    assert 0.69 < r1['occurrence_speed_mps'] < 0.75
    assert 6.45 < r7['occurrence_speed_mps'] < 6.7


@pytest.mark.parametrize('design, case', [(0, 1), (1, 7)])
def test_linear_critical_speed_column_is_stability_critical_speed(chart_1_7, design, case):
    row = chart_1_7.designs[design]
    hopf = critical_speed(CasterParams.from_case(case))
    assert row['critical_speed_mps'] == hopf.speed
    assert row['critical_frequency_hz'] == hopf.frequency_hz


def developed_run(params, v, duration):
    """Return a plain run from the developed shimmy the cycle search starts from, with no hit.

    At the cycle search's step: near the fold of case 7 the 2 ms default still moves the
    fold by more than the 0.01 m/s resolution.
    """
    return simulate(params, v, duration, pulses=[], z0=developed_shimmy(params, v),
                    h_max=H_MAX_CYCLE)


def late_amplitude(traj):
    return shimmy.amplitude(traj.a_lateral[traj.t > traj.t[-1] - 1.0])


@pytest.mark.parametrize('design, case', [(0, 1), (1, 7)])
def test_persistence_speed_is_where_a_developed_shimmy_stops_decaying(chart_1_7, design, case):
    row = chart_1_7.designs[design]
    params = CasterParams.from_case(case)
    v_p, below = row['persistence_speed_mps'], row['no_cycle_below_mps']
    assert v_p - below <= RESOLUTION * (1 + 1e-9)
    # Just below a fold the decay passes a ghost of the cycle and can take minutes (at
    # the bracket's lower end, 'undecided' within 600 s is possible): two steps further
    # down it is done within 300 s.
    assert late_amplitude(developed_run(params, below - 2 * RESOLUTION, 300.0)) < REST_MPS2
    kept = late_amplitude(developed_run(params, v_p, 300.0))
    assert kept == pytest.approx(row['cycle_amplitude_at_persistence_mps2'], rel=0.01)
    assert 0.0 < row['floquet_max_at_persistence'] < 1.0


def hit_run(params, v, duration):
    """Return a plain run with the standard hit, at the cycle search's step.

    Near the band's top the fate of the hit moves with the 2 ms default by more than the
    resolution.
    """
    return simulate(params, v, duration, pulses=[HalfSinePulse(t_start=T_HIT)],
                    h_max=H_MAX_CYCLE)


@pytest.mark.parametrize('case', range(1, 8))
def test_bistable_band_from_the_cycle_against_long_runs(chart_all, case):
    """Every case: inside the band a developed shimmy persists while the standard hit dies out.

    However long its vibration outlasts the ten-second window; at the band's top the hit
    ends on the cycle. Checked with plain simulate() runs, no section, no Newton.
    """
    row = chart_all.designs[case - 1]
    assert row['case'] == case
    lo, hi = row['bistable_band_mps']
    assert lo == row['persistence_speed_mps'] and hi == row['hit_persistence_speed_mps']
    assert lo <= row['hit_decays_below_mps'] < hi
    assert hi - row['hit_decays_below_mps'] <= RESOLUTION * (1 + 1e-9)
    assert row['bistable_band'].startswith(f'{lo:.3f} to {hi:.3f} m/s')
    params = CasterParams.from_case(case)
    for v in (lo, row['hit_decays_below_mps']):
        assert late_amplitude(hit_run(params, v, 120.0)) < REST_MPS2, v
        assert late_amplitude(developed_run(params, v, 120.0)) > 10.0, v
    kept = late_amplitude(developed_run(params, hi, 120.0))
    assert late_amplitude(hit_run(params, hi, 120.0)) == pytest.approx(kept, rel=0.01)


def test_bistable_band_of_case_7_holds_the_slow_decays_of_the_ten_second_criterion(chart_1_7):
    """Case 7: the ten-second shimmy at the occurrence speed is a slow decay of the hit.

    The band, from the cycle, reaches above it; a plain run shows both.
    """
    row = chart_1_7.designs[1]
    lo, hi = row['bistable_band_mps']
    assert lo <= row['occurrence_speed_mps'] < hi
    assert row['occurrence_is_slow_decay'] is True
    assert row['occurrence_speed_mps'] <= row['hit_decays_below_mps']
    tr = hit_run(CasterParams.from_case(7), row['occurrence_speed_mps'], 120.0)
    assert judge(tr.t, tr.a_lateral, T_HIT).shimmy
    assert late_amplitude(tr) < REST_MPS2


def test_bistable_band_of_case_1_hit_decays_developed_shimmy_persists(chart_1_7):
    row = chart_1_7.designs[0]
    lo, hi = row['bistable_band_mps']
    assert lo == row['persistence_speed_mps'] < hi == row['hit_persistence_speed_mps']
    v = 0.5 * (lo + hi)
    params = CasterParams.from_case(1)
    assert not shimmies(params, v, peak=20.0)
    assert late_amplitude(developed_run(params, v, 120.0)) > 10.0


def test_band_text_says_when_it_is_empty():
    """The band's cases, from the brackets of the two searches.

    No band is empty at Table III's values, so the rule is checked on its own.
    """
    from caster_bench.chart.chart import _persistence_columns
    from caster_bench.chart.speed_search import HitPersistence, Persistence
    same = _persistence_columns(Persistence(speed=6.5, none_below=6.49),
                                HitPersistence(speed=6.5, decays_below=6.49), 15.0)
    assert same['bistable_band_mps'] is None
    assert same['bistable_band'] == ('empty to the resolution: the first stable cycle and '
                                     "the hit's persistent shimmy both appear between 6.490 "
                                     'and 6.500 m/s')
    none = _persistence_columns(Persistence(none_below=15.0), HitPersistence(), 15.0)
    assert none['bistable_band'] == 'empty: no stable limit cycle up to 15 m/s'
    below = _persistence_columns(Persistence(speed=2.0, none_below=1.99),
                                 HitPersistence(speed=1.5, decays_below=1.49), 15.0)
    assert below['bistable_band_mps'] is None
    assert below['bistable_band'].startswith("empty: the hit's shimmy persists from 1.500")
    up = _persistence_columns(Persistence(speed=11.9, none_below=11.89), HitPersistence(),
                              15.0)
    assert up['bistable_band_mps'] == [11.9, None]
    assert up['bistable_band'].startswith('from 11.900 m/s up')


def test_points_table_and_summary_are_consistent(chart_1_7, tmp_path):
    from caster_bench.chart.chart import write_outputs
    import csv
    import json
    files = write_outputs(chart_1_7, tmp_path, plot=True)
    doc = json.loads(open(files['json']).read())
    assert len(doc['points']) == 2 * len(SPEEDS)
    assert [d['occurrence_speed_mps'] for d in doc['designs']] == [
        r['occurrence_speed_mps'] for r in chart_1_7.designs]
    with open(files['designs_csv']) as f:
        rows = list(csv.DictReader(f))
    assert math.isclose(float(rows[1]['critical_speed_mps']),
                        chart_1_7.designs[1]['critical_speed_mps'], rel_tol=0, abs_tol=0)
    with open(files['points_csv']) as f:
        pts = list(csv.DictReader(f))
    assert [p['shimmy'] == 'true' for p in pts[:len(SPEEDS)]] == [
        r['shimmy'] for r in chart_1_7.points[0]]
    assert open(files['plot'], 'rb').read(8) == b'\x89PNG\r\n\x1a\n'
