"""The cache: a re-run computes nothing; an interrupted sweep keeps its chunks and resumes."""

from __future__ import annotations

import dataclasses
import functools
import json

import pytest

from tests.chart._helpers import count_lines, counting_chunk, failing_chunk

import caster_bench.chart.cache as cache_mod
import caster_bench.chart.sweep as sweep_mod
from caster_bench.chart.cache import ResultCache
from caster_bench.chart.chart import compute_chart
from caster_bench.chart.designs import build_grid
from caster_bench.chart.sweep import (PointTask, ProcessExecutor, SerialExecutor, SweepEngine,
                                      SweepInterrupted)
from caster_sim.physics.params import CasterParams

SPEEDS = [0.4, 0.6, 0.8, 1.0, 1.3, 1.7, 2.2, 2.9]


@pytest.fixture
def count_simulate(monkeypatch):
    """Count the simulate() calls of the sweep (serial executor: in this process)."""
    calls = []
    real = sweep_mod.simulate

    def counted(*a, **kw):
        calls.append(a[1])
        return real(*a, **kw)
    monkeypatch.setattr(sweep_mod, 'simulate', counted)
    return calls


def _chart(grid, engine, **kw):
    try:
        return compute_chart(grid, engine, resolution=0.02, **kw)
    finally:
        engine.close()


def test_rerun_with_the_same_inputs_simulates_nothing(tmp_path, count_simulate):
    grid = build_grid([0.02, 0.035], SPEEDS)
    first = _chart(grid, SweepEngine(SerialExecutor(), cache=ResultCache(tmp_path)))
    n_first = len(count_simulate)
    assert n_first > 0
    count_simulate.clear()
    engine = SweepEngine(SerialExecutor(), cache=ResultCache(tmp_path))
    second = _chart(grid, engine)
    assert count_simulate == []
    assert all(s.simulated == 0 and s.cached == s.points for s in engine.stats.values())
    assert second.designs == first.designs
    assert second.points == first.points


def test_changed_input_is_computed_again(tmp_path, count_simulate):
    grid = build_grid([0.02], SPEEDS[:3])
    _chart(grid, SweepEngine(SerialExecutor(), cache=ResultCache(tmp_path)), persistence=False)
    count_simulate.clear()
    # Another threshold: every point is new.
    _chart(grid, SweepEngine(SerialExecutor(), cache=ResultCache(tmp_path)), persistence=False,
           threshold=2.0)
    assert len(count_simulate) >= 3


def test_key_covers_every_input(monkeypatch):
    base = PointTask.make(CasterParams.from_case(2), 1.0)
    keys = {base.key()}
    variants = [
        PointTask.make(CasterParams.from_case(2, c_A=0.02), 1.0),
        PointTask.make(CasterParams.from_case(2, mu_theta=0.002), 1.0),
        PointTask.make(CasterParams.from_case(3), 1.0),
        PointTask.make(CasterParams.from_case(2), 1.0 + 1e-12),
        PointTask.make(CasterParams.from_case(2), 1.0, peak=21.0),
        PointTask.make(CasterParams.from_case(2), 1.0, t_hit=0.6),
        PointTask.make(CasterParams.from_case(2), 1.0, pulse_duration=0.02),
        PointTask.make(CasterParams.from_case(2), 1.0, threshold=1.5),
        PointTask.make(CasterParams.from_case(2), 1.0, duration=13.0),
        PointTask.make(CasterParams.from_case(2), 1.0, peak=None, z0=(0, 0.01, 0, 0)),
    ]
    for t in variants:
        keys.add(t.key())
    assert len(keys) == 1 + len(variants)
    # The hint that picks the short look first is not an input of the result.
    assert dataclasses.replace(base, expect_decay=True).key() == base.key()
    # Nor is the code version left out.
    monkeypatch.setattr(cache_mod, '_code_version', 'another-version')
    assert base.key() not in keys


def test_interrupted_sweep_keeps_finished_chunks_and_resumes(tmp_path):
    grid = build_grid([0.02, 0.05], [0.3, 0.45, 0.6, 0.75, 0.9, 1.2, 1.6, 2.2, 3.0, 4.0, 5.5,
                                     7.5])
    cache_dir = tmp_path / 'cache'
    counter1, chunks1 = tmp_path / 'points1', tmp_path / 'chunks1'
    engine = SweepEngine(ProcessExecutor(2), cache=ResultCache(cache_dir),
                         evaluator=functools.partial(failing_chunk, counter=str(counter1),
                                                     chunks_file=str(chunks1), fail_after=3))
    with pytest.raises(SweepInterrupted) as info:
        _chart(grid, engine)
    assert isinstance(info.value.cause, _helpers_failure())
    assert 'resume' in str(info.value) and 'grid' in str(info.value)
    done = count_lines(counter1)
    assert done > 0 and done < grid.n_points
    kept = ResultCache(cache_dir)
    assert len(kept) == done            # every point computed before the failure is kept
    assert info.value.done == done

    counter2 = tmp_path / 'points2'
    engine2 = SweepEngine(ProcessExecutor(2), cache=ResultCache(cache_dir),
                          evaluator=functools.partial(counting_chunk, counter=str(counter2)))
    resumed = _chart(grid, engine2)
    assert engine2.stats['grid'].cached == done
    assert engine2.stats['grid'].simulated == grid.n_points - done
    assert count_lines(counter2) == sum(s.simulated for s in engine2.stats.values())

    clean = _chart(grid, SweepEngine(ProcessExecutor(2)))
    assert resumed.designs == clean.designs and resumed.points == clean.points


def _helpers_failure():
    from tests.chart._helpers import InjectedFailure
    return InjectedFailure


def test_torn_last_line_is_skipped_and_the_file_stays_usable(tmp_path):
    c = ResultCache(tmp_path)
    c.put_many([('a', {'shimmy': True}), ('b', {'shimmy': False})])
    with open(tmp_path / 'points.jsonl', 'ab') as f:
        f.write(b'{"k":"c","r":{"shi')       # a crash in the middle of a write
    c2 = ResultCache(tmp_path)
    assert len(c2) == 2 and c2.torn_lines == 1
    c2.put_many([('d', {'shimmy': None})])
    c3 = ResultCache(tmp_path)
    assert sorted(c3._data) == ['a', 'b', 'd'] and c3.torn_lines == 1
    lines = (tmp_path / 'points.jsonl').read_bytes().splitlines()
    assert json.loads(lines[-1]) == {'k': 'd', 'r': {'shimmy': None}}
