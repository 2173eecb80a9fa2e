"""The paper's occurrence-speed experiment, run on the ROS bench.

Ioi et al., Sec. IV-B: the running machine steps through speeds; at each, once the roller
has settled, the pendulum hits the caster and the vibration is watched; shimmy is a
vibration that goes on for more than ten seconds after the hit, and the lowest speed
with shimmy is the occurrence speed. Here the nodes do it on DDS: ``/treadmill`` sets the
speed, ``/caster_sim/reset`` puts the caster back to straight running before each hit
(as the operator steadies the caster on the rig), ``/pendulum/fire`` hits it and
``/shimmy_detector`` gives the verdict. The speeds are tried upwards until the first
shimmy; the bracket [last speed without, first with] is then narrowed by bisection with
the same search the design chart uses (:class:`caster_bench.chart.speed_search.
OccurrenceSearch`). Everything is recorded, one bag per case. With a swivel damper on the
bench (``damper=``, caster_bench.bench.definition.DAMPER) it is the occurrence speed of the
closed loop, beside the closed loop's linear critical speed (the continuous equivalent of
the simulator's digital loop, caster_sim.physics.actuator.digital_loop_equivalent).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

from caster_sim.physics.params import CasterParams, ParameterError, ParamSpec

from ..outputs import OutputFolder

RESOLUTION_MPS = 0.02       # default resolution of the refined occurrence speed
CONTROL_RATE_HZ = 1000      # the simulator's control periods (its default Imu rate)
SETTLE_S = 0.3              # simulated time between the reset and the hit
DEFAULT_SPEEDS = [round(0.25 * k, 2) for k in range(1, 33)]   # 0.25 to 8 m/s
# A hit the detector could not judge (e.g. its Imu reader fell behind) is fired again.
NOT_JUDGED_ATTEMPTS = 3
_RES = ParamSpec('m/s', 'resolution of the occurrence speed', 1.0e-3, 1.0)


@dataclass
class Trial:
    """One hit at one speed: the detector's verdict and what it measured."""

    speed_mps: float
    t_hit_s: float                  # simulated time of the hit [s]
    shimmy: bool
    verdict_time_s: float           # simulated time of the verdict [s], as every command
    amplitude_mps2: float
    frequency_hz: float
    imu_lost: int


@dataclass
class CaseResult:
    """One case of the experiment: its occurrence speed, the trials and the bag."""

    case: int
    eccentric_length_m: float
    occurrence_speed_mps: float | None
    no_shimmy_below_mps: float | None
    critical_speed_mps: float | None
    resolution_mps: float
    bag: str | None
    trials: list[Trial] = field(default_factory=list)
    # the swivel damper on the bench: gain, yaw_gain [N m s/rad, N m/rad], loop_delay_s [s]
    damper: dict | None = None

    def as_dict(self) -> dict:
        """As JSON can hold it: a frequency that could not be measured is null.

        Each trial also says its verdict's time after the hit (``verdict_after_hit_s``).
        """
        out = _finite(asdict(self))
        for t in out['trials']:
            t['verdict_after_hit_s'] = round(t['verdict_time_s'] - t['t_hit_s'], 9)
        return out


def _finite(x):
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def check_speeds(speeds) -> list[float]:
    """Check a non-empty, strictly increasing list of speeds within 0.05 to 15 m/s."""
    from caster_sim.physics.params import check_speed
    speeds = [check_speed(v) for v in speeds]
    if not speeds:
        raise ParameterError('the speed list is empty; give at least one speed')
    bad = [(a, b) for a, b in zip(speeds, speeds[1:]) if b <= a]
    if bad:
        raise ParameterError(f'speeds must increase strictly: {bad[0][1]:g} m/s follows '
                             f'{bad[0][0]:g} m/s')
    return speeds


def search_occurrence(trial: Callable[[float], Trial], speeds: list[float],
                      resolution: float = RESOLUTION_MPS,
                      log: Callable[[str], None] = lambda s: None):
    """Lowest speed with shimmy: upwards through ``speeds``, then bisection.

    Returns (occurrence speed or None, highest speed known without shimmy, trials).
    """
    from ..chart.speed_search import OccurrenceSearch    # numba: imported once it is needed
    resolution = _RES.check('resolution', resolution)
    trials: list[Trial] = []

    def run(v: float) -> dict:
        t = trial(v)
        trials.append(t)
        log(f"  {v:.3f} m/s: {'SHIMMY' if t.shimmy else 'no shimmy'} "
            f'(amplitude {t.amplitude_mps2:.3g} m/s^2, {t.frequency_hz:.3g} Hz)')
        return {'shimmy': t.shimmy}

    grid = []
    for v in speeds:
        grid.append(run(v))
        if grid[-1]['shimmy']:
            break
    search = OccurrenceSearch(speeds[:len(grid)], [grid], lambda d, v: v, resolution)
    while True:
        points = search.next_points()
        if not points:
            break
        for d, v, _ in points:
            search.feed(d, v, run(v))
    occ = search.out[0]
    return occ.speed, occ.below, trials


def bench_trial(client, settle_tol: float = 0.005, verdict_timeout: float = 120.0,
                attempts: int = NOT_JUDGED_ATTEMPTS, log: Callable[[str], None] = print):
    """Return the trial function for :func:`search_occurrence` on a running bench.

    A hit the detector did not judge (its Imu samples do not cover the window) is no
    verdict: the trial is repeated at the same speed, at most ``attempts`` times in all,
    then the error goes to the caller.
    """
    from ..bench.client import FireRefused, HitNotJudged

    def fire():
        while True:
            try:
                return client.fire()
            except FireRefused as exc:     # the pendulum still swings from the last hit
                if exc.t_ready is None:
                    raise
                client.wait_sim_time(exc.t_ready + 1e-3, timeout=60.0)

    def trial(v: float) -> Trial:
        client.set_speed(v)
        client.wait_speed_settled(v, tol=settle_tol, timeout=60.0)
        for attempt in range(1, attempts + 1):
            client.reset_caster()
            client.wait_sim_time(client.now() + SETTLE_S, timeout=60.0)
            t_hit = fire()
            try:
                verdict = client.wait_verdict(t_hit, timeout=verdict_timeout)
            except HitNotJudged as exc:
                if attempt == attempts:
                    raise
                log(f'  {v:.3f} m/s: {exc}; the trial is repeated')
                continue
            return Trial(v, t_hit, verdict.shimmy, verdict.t_verdict, verdict.amplitude,
                         verdict.frequency, verdict.imu_lost)
    return trial


def run_case(case: int, speeds: list[float], resolution: float, out_dir: Path,
             real_time_factor: float, record: bool = True,
             log: Callable[[str], None] = print, damper: dict | None = None,
             loop: dict | None = None) -> CaseResult:
    """Start the bench for ``case``, search its occurrence speed, stop the bench.

    ``damper``: the swivel damper's parameters (gain, yaw_gain, torque_limit_nm) to add it;
    ``loop``: the simulator's loop parameters (loop_delay_s and the actuator's).
    """
    from ..bench.client import DAMPER_ENDPOINTS, REQUIRED_ENDPOINTS, BenchClient
    from ..bench.definition import RECORDER, bench_nodes
    from ..bench.processes import Bench, config_dir

    params = CasterParams.from_case(case)
    hopf = bench_critical_speed(params, damper, loop)
    stamp = time.strftime('%Y%m%d_%H%M%S')
    bag_name = f'occurrence_case{case}_{stamp}'
    out_dir.mkdir(parents=True, exist_ok=True)
    nodes = bench_nodes(case, real_time_factor, config_dir=config_dir(),
                        without=() if record else (RECORDER,), output_dir=str(out_dir),
                        bag_name=bag_name, damper=damper, loop=loop)
    log(f'case {case} (eccentric length {1000 * params.eccentric_length:.0f} mm): '
        f'bench at real-time factor {real_time_factor:g}'
        + (f', swivel damper gain {damper["gain"]:g} N m s/rad, yaw gain '
           f'{damper.get("yaw_gain", 0.0):g} N m/rad, loop delay '
           f'{_loop_delay(loop):g} s' if damper else '')
        + (f', recording {out_dir / bag_name}' if record else ''))
    endpoints = REQUIRED_ENDPOINTS + (DAMPER_ENDPOINTS if damper else ())
    with Bench(nodes, log_dir=out_dir / f'{bag_name}_logs'), \
            BenchClient(required_endpoints=endpoints) as client:
        client.wait_ready(timeout=120.0)
        occ, below, trials = search_occurrence(bench_trial(client, log=log), speeds,
                                               resolution, log)
    return CaseResult(case, params.eccentric_length, occ, below,
                      None if hopf is None else hopf.speed, resolution,
                      str(out_dir / bag_name) if record else None, trials,
                      None if not damper else {
                          'gain': float(damper['gain']),
                          'yaw_gain': float(damper.get('yaw_gain', 0.0)),
                          'loop_delay_s': _loop_delay(loop)})


def _loop_delay(loop: dict | None) -> float:
    from caster_sim.physics.actuator import LOOP_DELAY_DEFAULT_S
    return float((loop or {}).get('loop_delay_s', LOOP_DELAY_DEFAULT_S))


def bench_critical_speed(params: CasterParams, damper: dict | None = None,
                         loop: dict | None = None):
    """Return the linear critical speed (HopfPoint or None) of the bench's caster.

    With the damper: the closed loop's, the simulator's digital loop at CONTROL_RATE_HZ
    taken as its continuous equivalent (loop delay plus half a control period).
    """
    from caster_sim.physics.stability import critical_speed
    if not damper:
        return critical_speed(params)
    from caster_sim.physics.actuator import Actuator, DamperGains, digital_loop_equivalent
    from caster_sim.physics.closed_loop import loop_critical_speed
    loop = loop or {}
    actuator = Actuator(**{k: float(loop[k])
                           for k in ('torque_limit_nm', 'bandwidth_hz', 'delay_s') if k in loop})
    gains = DamperGains(gain=float(damper['gain']), yaw_gain=float(damper.get('yaw_gain', 0)))
    return loop_critical_speed(params, gains, digital_loop_equivalent(
        actuator, _loop_delay(loop), 1.0 / CONTROL_RATE_HZ))


#: The files of the experiment in its --out folder (and fig_case<N>_<speed>mps.png).
OUTPUT_FILES = ('occurrence.json', 'occurrence.csv', 'fig13_occurrence_speed.png')
CASE_FIGURES = 'fig_case*_*mps.png'


def output_folder(out_dir) -> OutputFolder:
    """Return the experiment's --out folder (its own earlier files are replaced, no other)."""
    return OutputFolder(out_dir, '--out', 'occurrence')


def check_outputs(out_dir) -> None:
    """Refuse an --out folder that holds a user's file of an output's name (before the run)."""
    folder = output_folder(out_dir)
    folder.check(OUTPUT_FILES)
    folder.check(sorted(p.name for p in Path(out_dir).glob(CASE_FIGURES)))


def write_outputs(results: list[CaseResult], out_dir: Path) -> dict[str, str]:
    """Fig. 13 as data (JSON, CSV) and plot, and Figs. 10-12 from the bags, each whole."""
    import csv
    import io
    import json

    folder = output_folder(out_dir)
    folder.check(OUTPUT_FILES)
    files = {'json': str(out_dir / 'occurrence.json'), 'csv': str(out_dir / 'occurrence.csv'),
             'plot': str(out_dir / 'fig13_occurrence_speed.png')}
    folder.write_text('occurrence.json', json.dumps([r.as_dict() for r in results], indent=2,
                                                    allow_nan=False))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(['case', 'eccentric_length_m', 'occurrence_speed_mps',
                'no_shimmy_below_mps', 'critical_speed_mps', 'resolution_mps', 'bag'])
    for r in results:
        w.writerow([r.case, r.eccentric_length_m, _cell(r.occurrence_speed_mps),
                    _cell(r.no_shimmy_below_mps), _cell(r.critical_speed_mps),
                    r.resolution_mps, r.bag or ''])
    folder.write_text('occurrence.csv', buf.getvalue())
    _plot_occurrence_on_rig(results, Path(files['plot']), folder)
    for r in results:
        if r.case in (1, 4, 7) and r.bag and r.occurrence_speed_mps is not None:
            path = _plot_from_bag(r, folder)
            if path:
                files[f'fig_case{r.case}'] = path
    return files


def _cell(x):
    return '' if x is None or (isinstance(x, float) and not math.isfinite(x)) else repr(x)


def _plot_occurrence_on_rig(results: list[CaseResult], path: Path, folder) -> None:
    from ..figures import plot_occurrence_speeds
    damper = results[0].damper if results else None
    with_damper = (f", swivel damper g={damper['gain']:g} N m s/rad" if damper else '')
    plot_occurrence_speeds([r.eccentric_length_m for r in results],
                           [r.critical_speed_mps for r in results],
                           [('occurrence speed on the ROS bench' + with_damper,
                             [r.occurrence_speed_mps for r in results], 'o-b')], path,
                           'linear critical speed' + (' of the closed loop' if damper else ''),
                           folder=folder)


def _plot_from_bag(r: CaseResult, folder: OutputFolder) -> str | None:
    """Lateral acceleration of the lowest-speed shimmy hit, read back from the bag."""
    from ..analysis.hits import analyze_bag, response
    from ..figures import plot_lateral_acceleration

    shim = [t for t in r.trials if t.shimmy]
    if not shim:
        return None
    target = min(shim, key=lambda t: t.speed_mps)
    rec, hits = analyze_bag(r.bag)
    for hit in hits:
        if abs(hit.t_hit_s - target.t_hit_s) < 1e-3:
            t, a = response(rec, hit, before=0.5)
            path = folder.path / f'fig_case{r.case}_{target.speed_mps:.3f}mps.png'
            verdict = hit.recomputed_verdict_time_s
            plot_lateral_acceleration(t, a, path, f'Case {r.case}, v = {target.speed_mps:.3f} '
                                      'm/s (ROS bench, read from the bag)', t_hit=0.0,
                                      threshold=hit.threshold_mps2, note='shimmy',
                                      t_verdict=None if verdict is None
                                      else verdict - hit.t_hit_s, folder=folder)
            return str(path)
    return None
