"""The figures the commands write, read as a reader would: nothing hides what it shows.

Each figure is caught as it is saved (``caster_bench.figures.save_figure``, the one place
every plot goes through) and checked after layout: the legend lies outside the data area,
lines that mark different times can be told apart, the log speed axis says 0.5, 1, 2 (not
4x10^0), each design's verdicts on the chart are not drawn wider than its column, every
filled area has a legend entry.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import pytest

import caster_bench.figures as figures
from caster_bench.outputs import OutputFolder
from tests.bag._helpers import one_hit_bag


@contextmanager
def caught_figures():
    """Collect the figures saved inside the block (laid out and drawn, then saved)."""
    real, caught = figures.save_figure, []

    def save(fig, path, dpi=None, folder=None):
        fig.tight_layout()
        fig.canvas.draw()
        caught.append({'legends': [ax.get_legend() for ax in fig.axes],
                       'axes': list(fig.axes), 'fig': fig})
        return real(fig, path, dpi, folder=folder)
    figures.save_figure = save
    try:
        yield caught
    finally:
        figures.save_figure = real


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def assert_legend_off_the_data(ax):
    legend = ax.get_legend()
    assert legend is not None
    assert not _overlaps(legend.get_window_extent(), ax.get_window_extent()), \
        'the legend covers the data'


def vlines(ax) -> dict[str, tuple[float, str]]:
    """Label -> (x, linestyle) of the vertical lines of ``ax``."""
    out = {}
    for line in ax.get_lines():
        x = line.get_xdata()
        if len(x) == 2 and x[0] == x[1] and not line.get_label().startswith('_'):
            out[line.get_label()] = (float(x[0]), line.get_linestyle())
    return out


def sustained(t):
    return None if t < 0 else (20.0 * math.sin(2 * math.pi * 24 * t) if t > 1.0 else 0.0)


def decaying(t):
    if t < 1.0:
        return 0.0
    return 20.0 * math.exp(-6.0 * (t - 1.0)) * math.sin(2 * math.pi * 24 * (t - 1.0))


@pytest.mark.parametrize('ay, n, shimmy', ((sustained, 12_500, True),
                                           (decaying, 3_000, False)),
                         ids=('shimmy', 'decayed'))
def test_the_hit_plot_keeps_its_legend_off_the_data_and_shows_the_ten_seconds(
        tmp_path, ay, n, shimmy):
    from caster_bench.analysis.hit_plots import plot_hits
    from caster_bench.analysis.hits import analyze_bag
    bag = tmp_path / 'bag'
    one_hit_bag(bag, n, 1_000_000, ('/shimmy/detected', 'std_msgs/msg/Bool'), {},
                ay=ay)
    rec, hits = analyze_bag(str(bag))
    assert hits[0].recomputed_shimmy is shimmy
    with caught_figures() as caught:
        plot_hits(rec, hits, OutputFolder(tmp_path / 'plots', '--plot', 'analyze'))
    ax = caught[0]['axes'][0]
    assert_legend_off_the_data(ax)
    lines = vlines(ax)
    verdict = hits[0].recomputed_verdict_time_s - hits[0].t_hit_s
    if shimmy:     # the verdict is at the ten seconds: one line that says both
        (label,) = [k for k in lines if k.startswith('10 s')]
        assert 'verdict' in label and lines[label][0] == pytest.approx(10.0)
    else:          # two lines, two styles, both where they belong
        ten, = [v for k, v in lines.items() if k == '10 s after the hit']
        at, = [v for k, v in lines.items() if k.startswith('verdict')]
        assert ten[0] == 10.0 and at[0] == pytest.approx(verdict) and ten[1] != at[1]


def test_the_simulate_plot_marks_the_verdict_off_the_data(tmp_path):
    from caster_sim.physics.params import CasterParams
    from caster_sim.physics.simulate import simulate
    traj = simulate(CasterParams.from_case(1), 0.5, duration=3.0)
    with caught_figures() as caught:
        figures.plot_lateral_acceleration(traj.t, traj.a_lateral, tmp_path / 's.png',
                                          'case 1', t_hit=0.5, threshold=1.0,
                                          note='decayed', t_verdict=1.29)
    ax = caught[0]['axes'][0]
    assert_legend_off_the_data(ax)
    assert vlines(ax)['verdict (decayed) at t=1.290 s'][0] == 1.29


def _chart(eccentric_lengths, speeds):
    from caster_bench.chart.chart import compute_chart, plot_chart
    from caster_bench.chart.designs import build_grid
    from caster_bench.chart.sweep import SerialExecutor, SweepEngine
    engine = SweepEngine(SerialExecutor())
    try:
        result = compute_chart(build_grid(eccentric_lengths, speeds), engine,
                               persistence=False)
    finally:
        engine.close()
    return result, plot_chart


@pytest.mark.parametrize('eccentric_lengths', ([0.02], [0.02, 0.035, 0.05]),
                         ids=('one design', 'three designs'))
def test_the_chart_labels_speeds_plainly_and_draws_verdicts_only_at_the_designs(
        tmp_path, eccentric_lengths):
    result, plot_chart = _chart(eccentric_lengths, [0.4, 0.6, 1.0, 2.0, 4.0, 8.0])
    with caught_figures() as caught:
        plot_chart(result, tmp_path / 'chart.png')
    ax = caught[0]['axes'][0]
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert labels and all('times' not in s and '^' not in s and '$' not in s
                          for s in labels), labels
    assert {'0.5', '1', '2', '5'} <= set(labels), labels
    for mesh in ax.collections:
        if type(mesh).__name__ == 'QuadMesh':
            x = mesh.get_coordinates()[0, :, 0]
            assert np.max(np.diff(x)) <= 1.0 + 1e-9, 'a verdict drawn wider than 1 mm'
    centres = sorted(0.5 * (m.get_coordinates()[0, 0, 0] + m.get_coordinates()[0, -1, 0])
                     for m in ax.collections if type(m).__name__ == 'QuadMesh')
    assert centres == pytest.approx([1000 * e for e in eccentric_lengths])
    assert_legend_off_the_data(ax)


def test_the_map_names_its_grey_area_and_keeps_the_legend_off_the_data(tmp_path):
    from caster_bench.chart.map2d import Axis, compute_map, plot_map
    from caster_sim.physics.design import TEST_CASTER, Design
    from caster_sim.physics.params import CasterParams
    design = Design(CasterParams.from_case(1), mass=TEST_CASTER)
    res = compute_map(design, Axis('e', 'm', 0.02, 0.05, 30),
                      Axis('c_A', 'N*m*s/rad', 0.005, 0.05, 30), speed=2.5, samples=0)
    assert np.isnan(res.critical_speed).any()          # a grey area to name
    with caught_figures() as caught:
        plot_map(res, tmp_path / 'map.png')
    ax = caught[0]['axes'][0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any('no critical speed up to 15 m/s' in s for s in labels), labels
    assert any('linearly unstable at 2.5 m/s' in s for s in labels), labels
    assert_legend_off_the_data(ax)


def test_fig13_shows_the_critical_speed_of_a_single_case_and_keeps_the_legend_off(tmp_path):
    with caught_figures() as caught:
        figures.plot_occurrence_speeds([0.02], [1.225], [('bench', [1.25], 'o-b')],
                                       tmp_path / 'f.png')
    ax = caught[0]['axes'][0]
    critical = [ln for ln in ax.get_lines() if ln.get_label() == 'linear critical speed'][0]
    assert critical.get_marker() not in ('None', '', None)    # a point alone is seen
    assert_legend_off_the_data(ax)
