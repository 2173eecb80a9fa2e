"""The occurrence-speed experiment: its search, and the whole run on the real ROS bench."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from caster_bench.experiment.occurrence_speed import Trial, check_speeds, search_occurrence
from caster_sim.physics import shimmy
from caster_sim.physics.params import CasterParams, ParameterError
from caster_sim.physics.simulate import simulate

# scheduled first (conftest.py): the occurrence experiment on the bench (about 60 s of CPU, 2 min)
pytestmark = pytest.mark.heavy


def offline_trial(case: int):
    """One hit at speed v with the physics core and the criterion: the bench's trial, offline."""
    params = CasterParams.from_case(case)

    def trial(v: float) -> Trial:
        traj = simulate(params, v, 12.0)
        verdict = shimmy.judge(traj.t, traj.a_lateral, 0.5)
        return Trial(v, 0.5, verdict.shimmy, verdict.t_verdict, verdict.amplitude,
                     verdict.frequency, 0)
    return trial


def fine_occurrence(case: int, lo: float, hi: float, tol: float = 0.002) -> float:
    """Occurrence speed by plain bisection on [lo (decays), hi (shimmies)]."""
    trial = offline_trial(case)
    assert not trial(lo).shimmy and trial(hi).shimmy
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if trial(mid).shimmy else (mid, hi)
    return hi


def test_search_steps_up_then_bisects_to_the_resolution():
    calls = []
    trial = offline_trial(1)

    def counted(v):
        calls.append(v)
        return trial(v)

    occ, below, trials = search_occurrence(counted, [0.25, 0.5, 0.75, 1.0, 1.25], 0.02)
    # upwards until the first shimmy (0.75), never beyond it
    assert calls[:3] == [0.25, 0.5, 0.75] and max(calls) == 0.75
    assert occ - below <= 0.02 + 1e-12 and below < occ
    ref = fine_occurrence(1, 0.5, 0.75)
    assert below < ref <= occ + 0.002
    assert [t.speed_mps for t in trials] == calls


def test_no_shimmy_up_to_the_last_speed_gives_none():
    occ, below, trials = search_occurrence(offline_trial(7), [0.5, 1.0], 0.05)
    assert occ is None and below is None and len(trials) == 2


@pytest.mark.parametrize('speeds, fragment', [
    ([], 'empty'), ([0.5, 0.4], 'increase strictly'), ([0.5, 0.5], 'increase strictly'),
    ([0.01], 'speed=0.01'), ([float('nan')], 'speed=nan'), ([20.0], 'speed=20')])
def test_bad_speed_lists_are_refused_with_the_value(speeds, fragment):
    with pytest.raises(ParameterError, match=fragment.replace('(', r'\(')):
        check_speeds(speeds)


def test_occurrence_on_the_ros_bench(ros_env, tmp_path):
    """The real nodes on DDS: verdicts, the refined speed, the bag and the figures."""
    r = subprocess.run(['caster-bench', 'occurrence', '--case', '1', '--speeds', '0.5,0.9',
                        '--resolution', '0.1', '--json', '--out', str(tmp_path)],
                       env=ros_env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    (res,) = json.loads(r.stdout)
    assert {'case', 'eccentric_length_m', 'occurrence_speed_mps', 'critical_speed_mps',
            'bag'} <= set(res)
    speeds = [t['speed_mps'] for t in res['trials']]
    verdicts = {t['speed_mps']: t['shimmy'] for t in res['trials']}
    assert speeds[:2] == [0.5, 0.9] and verdicts[0.5] is False and verdicts[0.9] is True
    assert all(t['imu_lost'] == 0 for t in res['trials']), res['trials']
    occ, below = res['occurrence_speed_mps'], res['no_shimmy_below_mps']
    assert 0.5 <= below < occ <= 0.9 and occ - below <= 0.1 + 1e-9
    # the bench's bracket holds the occurrence speed of the physics core
    ref = fine_occurrence(1, 0.5, 0.9)
    assert below < ref <= occ + 0.002, (below, ref, occ)
    # one bag for the run, with every hit, and the plots
    bag = Path(res['bag'])
    assert (bag / 'metadata.yaml').is_file() and list(bag.glob(f'{bag.name}_0.mcap'))
    a = subprocess.run(['caster-bench', 'analyze', str(bag), '--json'], env=ros_env,
                       capture_output=True, text=True, timeout=120)
    assert a.returncode == 0, a.stderr
    hits = [json.loads(line) for line in a.stdout.splitlines() if line.strip()]
    assert len(hits) == len(res['trials'])
    assert [h['detector_shimmy'] for h in hits] == [t['shimmy'] for t in res['trials']]
    assert all(h['agree'] for h in hits), hits
    for name in ('occurrence.json', 'occurrence.csv', 'fig13_occurrence_speed.png'):
        assert (tmp_path / name).stat().st_size > 0, name
    assert list(tmp_path.glob('fig_case1_*mps.png'))
