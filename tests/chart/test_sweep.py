"""The sweep engine: early decisions are exact, designs interpolate Table II, bands."""

from __future__ import annotations

import numpy as np
import pytest

from tests.chart import _helpers  # noqa: F401

from caster_bench.chart.designs import build_grid, mass_properties
from caster_bench.chart.speed_search import hit_size_bands
from caster_bench.chart.sweep import PointTask, SweepEngine, _SHORT_MARGIN_S, evaluate_point
from caster_sim.physics.params import TABLE_II, CasterParams, ParameterError
from caster_sim.physics.simulate import simulate
from caster_sim.physics.shimmy import judge


@pytest.mark.parametrize('case, v', [(1, 0.4), (1, 0.66), (4, 1.2), (7, 5.0)])
def test_early_decision_is_the_verdict_of_the_full_run(case, v):
    params = CasterParams.from_case(case)
    early = evaluate_point(PointTask.make(params, v, expect_decay=True))
    full = evaluate_point(PointTask.make(params, v, expect_decay=False))
    tr = simulate(params, v, 12.0)
    direct = judge(tr.t, tr.a_lateral, 0.5)
    assert full['shimmy'] is direct.shimmy is False
    for rec in (early, full):
        assert rec['shimmy'] == direct.shimmy
        assert rec['t_verdict'] == direct.t_verdict
        assert rec['amplitude_mps2'] == direct.amplitude
    if early['z_end'] is None:   # decided by the short look: cheaper than the full run
        assert early['integrated_s'] < 12.0


def test_a_shorter_run_is_bitwise_the_prefix_of_the_longer_one():
    """What makes the early decision exact (all but the last two solver steps)."""
    params = CasterParams.from_case(3)
    full = simulate(params, 1.0, 12.0)
    short = simulate(params, 1.0, 2.5 + _SHORT_MARGIN_S)
    keep = short.t <= 2.5 + 1e-9
    assert np.array_equal(short.a_lateral[keep], full.a_lateral[:keep.sum()])
    assert np.array_equal(short.t[keep], full.t[:keep.sum()])


def test_undecided_short_look_falls_back_to_the_full_run():
    params = CasterParams.from_case(1)
    rec = evaluate_point(PointTask.make(params, 1.0, expect_decay=True))   # shimmies
    assert rec['shimmy'] is True and rec['z_end'] is not None
    assert rec['integrated_s'] > 12.0


def test_table_ii_interpolation():
    for case, (e, r_a, I_C) in TABLE_II.items():
        assert mass_properties(e)[:2] == (r_a, I_C)
        assert mass_properties(e)[2] == f'Table II case {case}'
    r_a, I_C, src = mass_properties(0.0225)
    assert r_a == pytest.approx(0.5 * (TABLE_II[1][1] + TABLE_II[2][1]))
    assert I_C == pytest.approx(0.5 * (TABLE_II[1][2] + TABLE_II[2][2]))
    assert 'interpolated linearly in Table II' in src
    with pytest.raises(ParameterError, match=r"0\.06 m is outside Table II's range"):
        mass_properties(0.06)
    # Both r_a and I_C given: no Table II needed.
    g = build_grid([0.06], [1.0], base={'r_a': 0.03, 'I_C': 6e-4})
    assert g.designs[0].params.r_a == 0.03 and g.designs[0].source == 'r_a, I_C given'


def test_grid_is_eccentric_lengths_times_params():
    g = build_grid([0.02, 0.03], [0.5, 1.0, 2.0], [('c_A', [0.01, 0.02]), ('peak', [5, 50])])
    assert len(g.designs) == 8 and g.n_points == 24
    d = g.designs[3]
    assert d.eccentric_length == 0.02 and d.params.c_A == 0.02 and d.peak == 50
    assert d.varied == (('c_A', 0.02), ('peak', 50.0))


def test_hit_size_bands():
    dec, shim = {'shimmy': False}, {'shimmy': True}
    info = hit_size_bands([1.0, 2.0, 3.0], {5.0: [dec, dec, shim], 200.0: [dec, shim, shim]},
                          {5.0: 2.6, 200.0: 1.7})
    assert info['grid_speeds'] == [{'speed_mps': 2.0, 'decays_at_peak_n': 5.0,
                                    'shimmies_at_peak_n': 200.0}]
    assert info['band'] == {'from_mps': 1.7, 'to_mps': 2.6, 'large_peak_n': 200.0,
                            'small_peak_n': 5.0}
    none = hit_size_bands([1.0], {5.0: [dec], 200.0: [dec]}, {5.0: None, 200.0: None})
    assert none['band'] is None


def test_chunks_cover_every_point_once():
    from caster_bench.chart.sweep import ProcessExecutor
    eng = SweepEngine(ProcessExecutor(2))
    items = list(range(101))
    chunks = eng._chunks(items)
    assert sorted(x for c in chunks for x in c) == items
    assert len(chunks[0]) >= len(chunks[-1])
