"""`analyze` never turns a hit nobody could judge into a verdict.

The detector's not-judged record is reported as such, and the recomputed criterion
refuses a window the bag's own samples do not cover (a bag written without DDS).
"""

from __future__ import annotations

import json
import math

from caster_bench.analysis.hits import analyze_bag
from caster_sim.ros.contract import (OUTCOME_UNJUDGED_START, OUTCOMES, Verdict,
                                     encode_verdict)
from tests.bag._helpers import one_hit_bag, run_cli

T_HIT = 1.0         # the hit of one_hit_bag


def _bag(path, imu_from: float, unjudged_record: bool, n: int = 4000) -> None:
    """Write a bag of 1 kHz Imu from ``imu_from`` s and a hit at 1 s announced at 0.9 s.

    Flat Imu: a caster at rest; optionally the detector's not-judged record of that hit.
    """
    v = Verdict(1.0, T_HIT, imu_from, OUTCOME_UNJUDGED_START, math.nan, math.nan, 2.5, 0)
    one_hit_bag(path, n, 1_000_000, ('/shimmy/verdict', 'std_msgs/msg/Float64MultiArray'),
                {1600: encode_verdict(v)} if unjudged_record else {},
                ay=lambda t: 0.0 if t >= imu_from - 1e-9 else None)


def test_a_bag_that_begins_after_the_hit_is_not_recomputed_as_decayed(tmp_path):
    _bag(tmp_path / 'late', imu_from=1.5, unjudged_record=False)
    _, (h,) = analyze_bag(str(tmp_path / 'late'))
    # flat samples from 0.5 s after the hit: the criterion alone would say "decayed"
    assert h.recomputed_shimmy is None and h.agree is None, h
    assert any('do not cover the hit' in n for n in h.notes), h.notes


def test_a_covered_flat_record_is_still_recomputed_as_decayed(tmp_path):
    _bag(tmp_path / 'covered', imu_from=0.0, unjudged_record=False)
    _, (h,) = analyze_bag(str(tmp_path / 'covered'))
    assert h.recomputed_shimmy is False, h


def test_the_detectors_not_judged_record_is_reported_as_not_judged(tmp_path):
    _bag(tmp_path / 'unjudged', imu_from=1.5, unjudged_record=True)
    r = run_cli('analyze', str(tmp_path / 'unjudged'), '--json')
    assert r.returncode == 0, r.stderr
    (h,) = [json.loads(line) for line in r.stdout.splitlines()]
    assert h['detector_shimmy'] is None and h['recomputed_shimmy'] is None, h
    assert h['detector_outcome'] == OUTCOMES[OUTCOME_UNJUDGED_START], h
    assert any('did not judge' in n for n in h['notes']), h['notes']
    r = run_cli('analyze', str(tmp_path / 'unjudged'))
    assert 'detector: not judged' in r.stdout, r.stdout
    assert 'DISAGREE' not in r.stdout + r.stderr
