"""The design chart: eccentric length x speed, where the caster shimmies and where not.

:func:`compute_chart` runs the sweep (every design at every speed, hit by the pendulum from
straight running), refines each design's occurrence speed (the paper's ten-second
criterion), finds its persistence speed (the lowest speed with a stable limit cycle,
:mod:`caster_sim.physics.cycle`) and its hit persistence speed (the lowest speed where the
hit ends on a persistent shimmy), from both the bistable band, and adds the linear
critical speed (:func:`caster_sim.physics.stability.critical_speed`). :func:`write_outputs`
writes the data (``chart_points.csv``: every point; ``chart_designs.csv``: one row per
design; ``chart.json``: both plus the inputs) and the plot (``chart.png``: one panel per
combination of the --param values).
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

from caster_sim.physics import shimmy
from caster_sim.physics.closed_loop import loop_critical_speed
from caster_sim.physics.cycle import H_MAX_CYCLE
from caster_sim.physics.stability import critical_speed

from ..outputs import OutputFolder
from .designs import PEAK, Design, DesignGrid, Pulse
from .speed_search import (HitPersistenceSearch, OccurrenceSearch, PersistenceSearch,
                           hit_size_bands, run_searches)
from .sweep import CycleTask, PointTask, SweepEngine

DEFAULT_RESOLUTION = 0.01     # m/s
EXPECT_DECAY_BELOW = 0.95     # of the linear critical speed: try the short run first


@dataclass
class ChartResult:
    """The chart's data: grid, point records, design summaries, hit bands, inputs, timing."""

    grid: DesignGrid
    points: list[list[dict]]              # [design][speed] result records
    designs: list[dict]                   # one summary row per design
    hit_bands: list[dict] = field(default_factory=list)
    inputs: dict = field(default_factory=dict)
    timing: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """Return the chart's summary for chart.json (all but the per-point rows)."""
        return {'inputs': self.inputs, 'designs': self.designs,
                'hit_size_bistability': self.hit_bands, 'stats': self.stats,
                'timing_s': self.timing}


def _task_factory(designs: list[Design], pulse: Pulse, duration: float, threshold: float,
                  crit: list[float | None], cycle_h_max: float, damper=None):
    def hit(d: int, v: float) -> PointTask:
        vc = crit[d]
        return PointTask.make(designs[d].params, v, peak=designs[d].peak,
                              t_hit=pulse.t_start, pulse_duration=pulse.duration,
                              duration=duration, threshold=threshold,
                              expect_decay=vc is None or v < EXPECT_DECAY_BELOW * vc,
                              damper=damper)

    def cycle(d: int, v: float) -> CycleTask:
        return CycleTask.make(designs[d].params, v, h_max=cycle_h_max)

    def fate(d: int, v: float) -> CycleTask:
        return CycleTask.make(designs[d].params, v, hit=(designs[d].peak, pulse.duration),
                              h_max=cycle_h_max)
    return hit, cycle, fate


def _persistence_columns(p, h, v_top) -> dict:
    """Return the persistence columns of one design (p, h None: not searched).

    Those are the persistence speed, its cycle, the hit's persistence and the bistable band.
    """
    r = {} if p is None or p.result is None else p.result
    cols = {
        'persistence_speed_mps': None if p is None else p.speed,
        'no_cycle_below_mps': None if p is None else p.none_below,
        'persistence_at_grid_bottom': None if p is None else p.at_grid_bottom,
        'cycle_amplitude_at_persistence_mps2': r.get('amplitude_mps2'),
        'cycle_frequency_at_persistence_hz': r.get('frequency_hz'),
        'floquet_max_at_persistence': r.get('floquet_max'),
        'hit_persistence_speed_mps': None if h is None else h.speed,
        'hit_decays_below_mps': None if h is None else h.decays_below,
        'hit_decay_time_at_occurrence_s': None if h is None else h.decay_at_occurrence_s,
        'bistable_band_mps': None,
    }
    if p is None:
        cols['bistable_band'] = 'not searched'
    elif p.speed is None:
        cols['bistable_band'] = f'empty: no stable limit cycle up to {v_top:g} m/s'
    elif h.speed is None:
        cols['bistable_band_mps'] = [p.speed, None]
        cols['bistable_band'] = (f'from {p.speed:.3f} m/s up: a stable cycle, and the hit '
                                 f'decays up to {v_top:g} m/s')
    elif h.decays_below is not None and p.speed <= h.decays_below + 1e-12:
        cols['bistable_band_mps'] = [p.speed, h.speed]   # [persistence, hit persistence)
        cols['bistable_band'] = (f'{p.speed:.3f} to {h.speed:.3f} m/s: a stable cycle, and '
                                 'straight running survives the hit')
    elif p.none_below is not None and h.speed <= p.none_below + 1e-12:
        cols['bistable_band'] = (f"empty: the hit's shimmy persists from {h.speed:.3f} m/s, "
                                 f'below the first stable cycle found ({p.speed:.3f} m/s)')
    else:
        lo = max(x for x in (p.none_below, h.decays_below, 0.0) if x is not None)
        cols['bistable_band'] = (
            f"empty to the resolution: the first stable cycle and the hit's persistent "
            f'shimmy both appear between {lo:.3f} and {min(p.speed, h.speed):.3f} m/s')
    return cols


def _slow_decay(o, h) -> bool | None:
    """Tell whether the ten-second shimmy at the occurrence speed is a slow decay of the hit.

    True: the hit decays there in the long run; False: it persists there; None: not
    searched, or the two speeds coincide to the resolution.
    """
    if h is None or o.speed is None:
        return None
    if h.decays_below is not None and o.speed <= h.decays_below + 1e-12:
        return True
    return False if h.speed is not None and h.speed <= o.speed + 1e-12 else None


def check_duration(duration: float, pulse: Pulse = Pulse()) -> float:
    """``duration`` [s], or a ParameterError if a run that long cannot give a verdict."""
    if duration < pulse.t_start + shimmy.DURATION_S + shimmy.WINDOW_S:
        from caster_sim.physics.params import ParameterError
        raise ParameterError(
            f'duration={duration:g} s is too short for the ten-second criterion: it needs '
            f'at least {pulse.t_start + shimmy.DURATION_S + shimmy.WINDOW_S:g} s (the hit at '
            f'{pulse.t_start:g} s + {shimmy.DURATION_S:g} s + one {shimmy.WINDOW_S:g} s '
            'window)')
    return duration


def compute_chart(grid: DesignGrid, engine: SweepEngine, pulse: Pulse = Pulse(),
                  duration: float = 12.0, threshold: float = shimmy.THRESHOLD_MPS2,
                  resolution: float = DEFAULT_RESOLUTION, persistence: bool = True,
                  cycle_h_max: float = H_MAX_CYCLE, gains=None,
                  actuator=None) -> ChartResult:
    """Compute the chart's data and return it as a :class:`ChartResult`.

    Grid verdicts, occurrence, persistence, hit persistence and critical speeds, bistable
    bands (``persistence=False``: no cycle search, no band; ``cycle_h_max``: the cycle
    search's largest step [s]).

    ``gains``, ``actuator``: the swivel damper in the loop (physics/actuator.py) of every
    run, and the closed loop's critical speed; the limit-cycle search has no damper, so
    with one the persistence search is off.
    """
    check_duration(duration, pulse)
    timing = {}
    t0 = time.perf_counter()
    designs, speeds = grid.designs, grid.speeds
    damper = PointTask.damper_of(gains, actuator)
    if damper is None:
        crit_pts = [critical_speed(d.params) for d in designs]
    else:
        crit_pts = [loop_critical_speed(d.params, gains, actuator) for d in designs]
        persistence = False
    crit = [None if h is None else h.speed for h in crit_pts]
    timing['linear_s'] = time.perf_counter() - t0
    hit, cycle, fate = _task_factory(designs, pulse, duration, threshold, crit, cycle_h_max,
                                     damper)

    t1 = time.perf_counter()
    tasks = [hit(d, v) for d in range(len(designs)) for v in speeds]
    flat = engine.run(tasks, phase='grid')
    n = len(speeds)
    points = [flat[d * n:(d + 1) * n] for d in range(len(designs))]
    timing['grid_s'] = time.perf_counter() - t1

    t2 = time.perf_counter()
    search = OccurrenceSearch(speeds, points, hit, resolution)
    more = [PersistenceSearch(speeds, points, cycle, resolution),
            HitPersistenceSearch(speeds, search, fate, resolution)] if persistence else []
    run_searches(engine, [search] + more)
    occ = search.out
    pers, fates = (more[0].out, more[1].out) if more else (None, None)
    timing['refine_and_persistence_s'] = time.perf_counter() - t2

    rows = []
    for d, design in enumerate(designs):
        o, h = occ[d], crit_pts[d]
        p = pers[d] if pers is not None else None
        f = fates[d] if fates is not None else None
        row = {
            'design': d,
            'eccentric_length_m': design.eccentric_length,
            'case': design.case,
            'mass_properties': design.source,
            'r_a_m': design.params.r_a,
            'I_C_kgm2': design.params.I_C,
            **{name: value for name, value in design.varied},
            'peak_n': design.peak,
            'critical_speed_mps': None if h is None else float(h.speed),
            'critical_frequency_hz': None if h is None else float(h.frequency_hz),
            'occurrence_speed_mps': o.speed,
            'no_shimmy_below_mps': o.below,
            'occurrence_below_grid': o.below_grid,
            'occurrence_frequency_hz': None if o.result is None else o.result.get(
                'frequency_hz'),
            'shimmy_speeds': sum(1 for r in points[d] if r.get('shimmy') is True),
            **_persistence_columns(p, f, speeds[-1]),
            'occurrence_is_slow_decay': _slow_decay(o, f),
        }
        rows.append(row)

    bands = []
    if any(name == PEAK for name, _ in grid.axes):
        groups: dict[tuple, dict[float, int]] = {}
        for d, design in enumerate(designs):
            key = (design.eccentric_length,) + tuple(
                (nm, v) for nm, v in design.varied if nm != PEAK)
            groups.setdefault(key, {})[design.peak] = d
        for key, by_peak in groups.items():
            info = hit_size_bands(speeds, {pk: points[d] for pk, d in by_peak.items()},
                                  {pk: occ[d].speed for pk, d in by_peak.items()})
            bands.append({'eccentric_length_m': key[0], **dict(key[1:]), **info})

    stats = {'points': {ph: vars(s).copy() for ph, s in engine.stats.items()},
             'wall_s': dict(engine.wall)}
    inputs = {
        'eccentric_lengths_m': sorted({d.eccentric_length for d in designs}),
        'speeds_mps': speeds,
        'params': {name: values for name, values in grid.axes},
        'overrides': dict(grid.base),
        'pulse': {'t_start_s': pulse.t_start, 'duration_s': pulse.duration},
        'duration_s': duration, 'threshold_mps2': threshold,
        'criterion_s': shimmy.DURATION_S, 'window_s': shimmy.WINDOW_S,
        'resolution_mps': resolution, 'persistence': persistence,
        'cycle_h_max_s': cycle_h_max,
        'damper': None if damper is None else dict(zip(
            ('gain', 'yaw_gain', 'torque_limit_nm', 'bandwidth_hz', 'delay_s'), damper)),
        'interpolated': sorted({d.eccentric_length for d in designs if d.case is None}),
        'note': 'r_a and I_C between Table II cases are interpolated linearly in Table II',
    }
    timing['total_s'] = time.perf_counter() - t0
    return ChartResult(grid=grid, points=points, designs=rows, hit_bands=bands,
                       inputs=inputs, timing=timing, stats=stats)


# ------------------------------------------------------------------------------ outputs

def _cell(x):
    if x is None:
        return ''
    if isinstance(x, bool):
        return 'true' if x else 'false'
    if isinstance(x, float):
        return '' if not math.isfinite(x) else repr(x)
    if isinstance(x, (list, tuple)):
        return ';'.join(_cell(v) for v in x)
    return str(x)


def point_rows(result: ChartResult) -> list[dict]:
    """Return one row per (design, speed) point: the design, the speed [m/s] and its verdict."""
    out = []
    for d, design in enumerate(result.grid.designs):
        for v, r in zip(result.grid.speeds, result.points[d]):
            out.append({
                'design': d, 'eccentric_length_m': design.eccentric_length,
                **{name: value for name, value in design.varied},
                'peak_n': design.peak, 'speed_mps': v, 'shimmy': r.get('shimmy'),
                'verdict_time_s': r.get('t_verdict'),
                'amplitude_mps2': r.get('amplitude_mps2'),
                'frequency_hz': r.get('frequency_hz'),
            })
    return out


def _csv_text(rows: list[dict]) -> str:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in cols])
    return buf.getvalue()


def _json_safe(x):
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


#: The files of a chart in its --out folder.
CHART_FILES = ('chart_points.csv', 'chart_designs.csv', 'chart.json', 'chart.png')


def output_folder(out_dir) -> OutputFolder:
    """Return the chart's --out folder (its own earlier files are replaced, no other)."""
    return OutputFolder(out_dir, '--out', 'chart')


def write_outputs(result: ChartResult, out_dir, plot: bool = True) -> dict[str, str]:
    """Write chart_points.csv, chart_designs.csv, chart.json (and chart.png) into ``out_dir``.

    Each file is written whole (caster_bench.outputs); a file of the same name that is not
    an earlier chart's is refused before any is written. Return the paths by kind.
    """
    folder = output_folder(out_dir)
    folder.check(CHART_FILES if plot else CHART_FILES[:3])
    out = folder.path
    files = {'points_csv': out / 'chart_points.csv', 'designs_csv': out / 'chart_designs.csv',
             'json': out / 'chart.json'}
    folder.write_text('chart_points.csv', _csv_text(point_rows(result)))
    folder.write_text('chart_designs.csv', _csv_text(result.designs))
    doc = _json_safe({**result.summary(), 'points': point_rows(result)})
    folder.write_text('chart.json', json.dumps(doc, indent=1, allow_nan=False) + '\n')
    if plot:
        files['plot'] = plot_chart(result, out / 'chart.png', folder)
    return {k: str(v) for k, v in files.items()}


COLUMN_MM = 1.0     # largest width of a design's column of verdicts on the chart [mm]


def plot_chart(result: ChartResult, path, folder: OutputFolder | None = None) -> Path:
    """Plot eccentric length [mm] x speed [m/s] to ``path``; return the path.

    Shimmy cells shaded (the ten-second criterion), the linear critical speed, the
    occurrence speed, the persistence speed (a stable limit cycle), the hit persistence
    speed and the bistable band between the last two; one panel per --param combination.
    """
    import numpy as np
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from caster_sim.physics.params import CasterParams

    from ..figures import plain_log_ticks, plt, save_figure  # selects the Agg backend
    from .designs import E_MAX, E_MIN, mass_properties

    path = Path(path)
    grid = result.grid
    groups: dict[tuple, list[int]] = {}
    for d, design in enumerate(grid.designs):
        groups.setdefault(design.group, []).append(d)
    n = len(groups)
    cols = min(n, 3)
    rows = int(math.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.6 * cols, 5.2 * rows), dpi=110,
                             squeeze=False)
    speeds = np.asarray(grid.speeds)
    # Speed cell edges: midway between grid speeds (geometric midpoints).
    if len(speeds) > 1:
        mids = np.sqrt(speeds[:-1] * speeds[1:])
        v_edges = np.concatenate([[speeds[0] ** 2 / mids[0]], mids, [speeds[-1] ** 2 / mids[-1]]])
    else:
        v_edges = np.array([speeds[0] * 0.95, speeds[0] * 1.05])
    for ax, (group, idx) in zip(axes.flat, groups.items()):
        e = np.array([grid.designs[d].eccentric_length for d in idx]) * 1000
        # Each design's verdicts in a column at most COLUMN_MM wide: the chart knows the
        # verdicts at the designs, not between them.
        half = 0.5 * min(COLUMN_MM, float(np.min(np.diff(e))) if len(e) > 1 else COLUMN_MM)
        pad = max(2.5, half)
        for ee, d in zip(e, idx):
            shim = np.array([[1.0 if r.get('shimmy') is True else 0.0
                              for r in result.points[d]]])
            ax.pcolormesh([ee - half, ee + half], v_edges, shim.T, cmap=ListedColormap(
                ['#ffffff', '#f4a582']), vmin=0, vmax=1, shading='flat')
        rws = [result.designs[d] for d in idx]
        # Linear critical speed: a smooth curve through Table II (interpolated) when the
        # designs are pure Table II designs, else at the designs only.
        base = grid.designs[idx[0]]
        if base.source.startswith(('Table II', 'r_a, I_C interpolated')):
            e_fine = np.linspace(max(E_MIN, e[0] / 1000), min(E_MAX, e[-1] / 1000), 41)
            vc_fine = []
            for ee in e_fine:
                r_a, I_C, _ = mass_properties(ee)
                pp = base.params.as_dict() | {'eccentric_length': ee, 'r_a': r_a, 'I_C': I_C}
                h = critical_speed(CasterParams(**pp, case=None))
                vc_fine.append(np.nan if h is None else h.speed)
            ax.plot(e_fine * 1000, vc_fine, color='tab:blue', lw=1.4,
                    marker='D' if len(e) == 1 else None, ms=4,
                    label='linear critical speed')
        else:
            ax.plot(e, [np.nan if r['critical_speed_mps'] is None else r['critical_speed_mps']
                        for r in rws], color='tab:blue', lw=1.4, label='linear critical speed')
        vo = [np.nan if r['occurrence_speed_mps'] is None else r['occurrence_speed_mps']
              for r in rws]
        ax.plot(e, vo, 'o-', color='tab:red', ms=4, lw=1.2,
                label=f'occurrence speed ({grid.designs[idx[0]].peak:g} N hit)')
        if len(e) <= 12:
            for ee, v in zip(e, vo):
                if np.isfinite(v):
                    ax.annotate(f'{v:.2f}', (ee, v), textcoords='offset points',
                                xytext=(-4, 6), ha='right', fontsize=6.5, color='tab:red')
        vp = [np.nan if r.get('persistence_speed_mps') is None else r['persistence_speed_mps']
              for r in rws]
        if np.isfinite(vp).any():
            ax.plot(e, vp, 'v--', color='tab:green', ms=4, lw=1.0,
                    label='persistence speed (lowest stable limit cycle)')
        vh = [np.nan if r.get('hit_persistence_speed_mps') is None else
              r['hit_persistence_speed_mps'] for r in rws]
        if np.isfinite(vh).any():
            ax.plot(e, vh, '^:', color='tab:purple', ms=4, lw=1.0,
                    label='hit persistence speed (the hit ends on the cycle)')
        for ee, r in zip(e, rws):
            b = r.get('bistable_band_mps')
            if b and b[1] is not None:
                ax.plot([ee, ee], b, color='tab:purple', lw=6, alpha=0.7,
                        solid_capstyle='butt')
                ax.plot([ee], [b[0]], marker='_', ms=10, mew=2, color='tab:purple')
        ax.set_xlim(e[0] - pad, e[-1] + pad)
        ax.set_yscale('log')
        ax.set_ylim(v_edges[0], v_edges[-1])
        plain_log_ticks(ax.yaxis)
        ax.set_xlabel('eccentric length r_a + r_p [mm]')
        ax.set_ylabel('roller speed [m/s]')
        fixed = [f'{nm}={v:g}' for nm, v in grid.base.items()]
        title = ', '.join([f'{nm}={v:g}' for nm, v in group] + fixed) or 'Table III parameters'
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, which='both')
        handles, _ = ax.get_legend_handles_labels()
        handles += [Patch(color='#f4a582', label='shimmy (vibration > 10 s after the hit), '
                          'at each design'),
                    Patch(color='tab:purple', alpha=0.7,
                          label='bistable: a stable limit cycle, and straight\n'
                                'running survives the hit (empty: no bar)')]
        # below the panel, never on the data
        ax.legend(handles=handles, fontsize=6.5, loc='upper center', ncol=2,
                  bbox_to_anchor=(0.5, -0.16), frameon=False)
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    fig.suptitle('Design chart: shimmy of the caster (Ioi et al. model)', fontsize=10)
    return save_figure(fig, path, folder=folder)
