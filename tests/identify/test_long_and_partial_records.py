"""Long and partial records: calibrate's cost is bounded, a cut-off line is not used.

* a CSV whose last line has no line break (what a writer killed half-way leaves) loses that
  line, and the user is told;
* the model runs at most ``window`` + MODEL_SETTLE_S seconds however long the record, and
  the fitted value does not move with that bound: on a 24 s record (1 s window), the fit
  with the model cut to 10 s agrees with the fit with the model run as long as the record
  within a tenth of its 95 % interval.
"""

from __future__ import annotations

import numpy as np
import pytest

import caster_bench.identify.calibrate as cal_mod
from caster_bench.identify.calibrate import MODEL_SETTLE_S, calibrate, target
from caster_bench.identify.records import read_csv, write_csv
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate


def test_a_last_line_without_its_break_is_not_used_and_said(tmp_path):
    t = np.arange(1, 501) * 1e-3
    path = tmp_path / 'cut.csv'
    text = 'time_s,accel_y_mps2\n' + ''.join(f'{float(x)!r},1.0\n' for x in t)
    path.write_text(text + '0.501,1.2')            # cut in the middle of a row
    notes: list[str] = []
    tt, a = read_csv(str(path), notes)
    assert tt.size == 500 and tt[-1] == t[-1]
    assert len(notes) == 1 and 'line 502' in notes[0] and 'cut off' in notes[0]
    path.write_text(text)
    notes.clear()
    assert read_csv(str(path), notes)[0].size == 500 and notes == []


def test_the_model_runs_at_most_window_plus_settling():
    t = np.arange(0, 200_000) * 1e-3
    a = 5.0 * np.sin(2 * np.pi * 22.0 * t)
    tgt = target(t, a, 'long', 4.0)
    assert tgt.model_duration == pytest.approx(4.0 + MODEL_SETTLE_S, abs=2e-3)
    short = target(t[:12_000], a[:12_000], 'short', 4.0)
    assert short.model_duration == pytest.approx(11.999)


@pytest.fixture(scope='module')
def long_record(tmp_path_factory):
    """Return (t, a) of 24 s of a case 1 shimmy at 2 m/s with K_Ay 12 % off Table III."""
    true = CasterParams.from_case(1).replace(K_Ay=32400.0 * 0.88)
    tr = simulate(true, 2.0, 24.0)
    path = tmp_path_factory.mktemp('long') / 'long.csv'
    write_csv(str(path), tr.t, tr.a_lateral)
    return read_csv(str(path))


def test_the_bound_does_not_move_the_fit(long_record, monkeypatch):
    t, a = long_record
    start = CasterParams.from_case(1)
    monkeypatch.setattr(cal_mod, 'MODEL_SETTLE_S', 9.0)      # the model: 10 s of the 24 s
    tgt = target(t, a, 'long', 1.0)
    assert tgt.model_duration == pytest.approx(10.0, abs=2e-3)
    bounded = calibrate(tgt, start, 2.0, ['K_Ay'])
    monkeypatch.setattr(cal_mod, 'MODEL_SETTLE_S', 1e6)      # the model as long as the record
    full = calibrate(target(t, a, 'long', 1.0), start, 2.0, ['K_Ay'])
    lo, hi = full.ci95['K_Ay']
    assert abs(bounded.fitted['K_Ay'] - full.fitted['K_Ay']) < 0.1 * (hi - lo)
    assert abs(full.fitted['K_Ay'] / (32400.0 * 0.88) - 1.0) < 0.01
