"""The designs of a chart: eccentric lengths (Table II, interpolated) times chosen parameters.

A design is one complete set of physical parameters plus the pendulum's peak force. The
chart's first axis is the eccentric length ``e = r_a + r_p``; ``r_a`` and ``I_C`` belong to
it (Table II gives them per case at the 150 mm fork height). Between the Table II cases they
are **interpolated linearly in Table II** (the paper gives nothing in between; a linear
interpolation is what the 3D-CAD numbers suggest: r_a grows by about 3.1 mm per 5 mm and I_C
smoothly); outside 20 to 50 mm nothing is extrapolated. Every other axis is an override of a
physical parameter of :data:`caster_sim.physics.params.SPECS` (``c_A``, ``mu_theta``,
``K_Ay``, ``m_C``, ...) or ``peak``, the pendulum's peak force [N].
"""

from __future__ import annotations

import itertools
import math
import os
from dataclasses import dataclass, field

import numpy as np

from caster_sim.physics.inputs import PULSE_SPECS, HalfSinePulse
from caster_sim.physics.params import (SPECS, TABLE_II, CasterParams, ParameterError,
                                       ParamSpec, check_speed, value_text)

PEAK = 'peak'
#: Names --param accepts: the physical parameters except the chart's own axis, plus peak.
PARAM_NAMES = tuple(n for n in SPECS if n != 'eccentric_length') + (PEAK,)

_E_TABLE = np.array([TABLE_II[c][0] for c in sorted(TABLE_II)])
_RA_TABLE = np.array([TABLE_II[c][1] for c in sorted(TABLE_II)])
_IC_TABLE = np.array([TABLE_II[c][2] for c in sorted(TABLE_II)])
E_MIN, E_MAX = float(_E_TABLE[0]), float(_E_TABLE[-1])

# Memory one point of the grid takes in this process: its task, its result record (about
# 1 kB with the end state, kept by the cache too) and its rows of the output tables; the
# peak during a 7 x 60 chart, measured with tracemalloc, is 1.4 kB per point on top of the
# result records. 4 kB per point is the bound used to refuse a grid.
BYTES_PER_POINT = 4096
MAX_MEMORY_FRACTION = 0.5   # of the memory available when the chart starts
MAX_RANGE_POINTS = 10_000   # values of one START:STOP:N range (before any grid is built)


def table_ii_case(e: float) -> int | None:
    """Return the Table II case with eccentric length ``e`` [m], or None between cases."""
    for case, (e_case, _, _) in TABLE_II.items():
        if abs(e - e_case) <= 1e-12:
            return case
    return None


def mass_properties(e: float) -> tuple[float, float, str]:
    """(r_a [m], I_C [kg m^2], source) at eccentric length ``e`` [m] from Table II.

    Exact at the seven cases; linear interpolation in Table II between them (stated in
    ``source``); a ParameterError outside Table II's 20 to 50 mm.
    """
    e = SPECS['eccentric_length'].check('eccentric_length', e)
    if not E_MIN - 1e-12 <= e <= E_MAX + 1e-12:
        raise ParameterError(
            f"eccentric length {e:g} m is outside Table II's range [{E_MIN:g}, {E_MAX:g}] m: "
            'r_a and I_C are interpolated linearly in Table II, never extrapolated '
            '(give r_a and I_C with --param to go outside it)')
    case = table_ii_case(e)
    if case is not None:
        _, r_a, I_C = TABLE_II[case]
        return r_a, I_C, f'Table II case {case}'
    r_a = float(np.interp(e, _E_TABLE, _RA_TABLE))
    I_C = float(np.interp(e, _E_TABLE, _IC_TABLE))
    return r_a, I_C, 'r_a, I_C interpolated linearly in Table II'


@dataclass(frozen=True)
class Design:
    """One caster design of the chart: its parameters, its hit and what varies."""

    params: CasterParams
    peak: float
    varied: tuple[tuple[str, float], ...] = ()   # the --param values of this design
    source: str = ''                              # where r_a and I_C come from
    index: int = 0

    @property
    def eccentric_length(self) -> float:
        """The design's eccentric length e [m]."""
        return self.params.eccentric_length

    @property
    def case(self) -> int | None:
        """The Table II case of the design's eccentric length, or None between cases."""
        return table_ii_case(self.params.eccentric_length)

    @property
    def group(self) -> tuple[tuple[str, float], ...]:
        """The varied values other than the eccentric length: one chart panel each."""
        return self.varied

    def label(self) -> str:
        """Return a short label: e in mm and the varied parameters."""
        parts = [f'e={1000 * self.eccentric_length:g} mm']
        parts += [f'{n}={v:g}' for n, v in self.varied]
        return ', '.join(parts)


@dataclass(frozen=True)
class Pulse:
    """The pendulum hit of the chart (its peak varies per design)."""

    t_start: float = 0.5
    duration: float = 0.010

    def at(self, peak: float) -> HalfSinePulse:
        """Return the chart's half-sine pulse with peak force ``peak`` [N]."""
        return HalfSinePulse(t_start=self.t_start, peak=peak, duration=self.duration)


def parse_values(text: str, what: str) -> list[float]:
    """'a,b,c' or 'START:STOP:N' (N values; geometric for speeds, see callers) -> floats."""
    text = text.strip()
    if not text:
        raise ParameterError(f'{what}: the list is empty; give at least one value')
    if text.count(',') >= MAX_RANGE_POINTS:
        raise ParameterError(f'{what}: {text.count(",") + 1} values, more than '
                             f'{MAX_RANGE_POINTS}')
    out = []
    for item in text.split(','):
        item = item.strip()
        if not item:
            raise ParameterError(f'{what}={text!r}: an empty entry in the list')
        try:
            out.append(float(item))
        except ValueError:
            raise ParameterError(f'{what}={text!r}: {item!r} is not a number') from None
    return out


def parse_range(text: str, what: str, geometric: bool) -> list[float]:
    """Parse a list 'a,b,c' or a range 'START:STOP:N' (geometric or linear spacing)."""
    text = text.strip()
    if ':' in text:
        bits = text.split(':')
        if len(bits) != 3:
            raise ParameterError(f'{what}={text!r}: a range is START:STOP:N')
        try:
            lo, hi, n = float(bits[0]), float(bits[1]), int(bits[2])
        except ValueError:
            raise ParameterError(f'{what}={text!r}: a range is START:STOP:N with a whole N') \
                from None
        if not 2 <= n <= MAX_RANGE_POINTS:
            raise ParameterError(f'{what}={text!r}: N={n} is outside [2, {MAX_RANGE_POINTS}] '
                                 '(one value: give it alone, without START:STOP:N)')
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ParameterError(f'{what}={text!r}: START and STOP must be finite')
        if not hi > lo:
            raise ParameterError(f'{what}={text!r}: STOP={value_text(hi)} must be above '
                                 f'START={value_text(lo)}')
        if geometric and lo <= 0.0:
            raise ParameterError(f'{what}={text!r}: START={value_text(lo)} must be > 0 '
                                 '(geometric)')
        values = np.geomspace(lo, hi, n) if geometric else np.linspace(lo, hi, n)
        return [float(v) for v in values]
    return parse_values(text, what)


def check_sorted(values: list[float], what: str) -> list[float]:
    """Return ``values`` if not empty and strictly increasing, else raise a ParameterError."""
    if not values:
        raise ParameterError(f'{what}: the list is empty; give at least one value')
    for a, b in zip(values, values[1:]):
        if not b > a:
            shown = ', '.join(value_text(v) for v in values[:20]) + (
                ', ...' if len(values) > 20 else '')
            raise ParameterError(
                f'{what} must increase strictly: {value_text(b)} follows {value_text(a)} '
                f'(in {shown})')
    return values


def check_speeds(speeds) -> list[float]:
    """Return the speeds [m/s], each checked, if they increase strictly (else ParameterError)."""
    speeds = [check_speed(v, 'speed') for v in speeds]
    return check_sorted(speeds, 'speeds')


def parse_param(item: str) -> tuple[str, list[float]]:
    """'NAME=v1,v2,...' -> (NAME, values), every value checked against its range."""
    name, sep, values = item.partition('=')
    name = name.strip()
    if not sep:
        raise ParameterError(f'--param {item!r} must be NAME=v1,v2,...')
    if name == 'eccentric_length':
        raise ParameterError("--param eccentric_length: the eccentric length is the chart's "
                             'own axis; use --eccentric-lengths')
    if name not in PARAM_NAMES:
        raise ParameterError(f'unknown parameter {name!r} in --param {item!r}; '
                             f"known: {', '.join(PARAM_NAMES)}")
    spec = PULSE_SPECS['peak'] if name == PEAK else SPECS[name]
    vals = [spec.check(name, v) for v in parse_values(values, f'--param {name}')]
    if len(set(vals)) != len(vals):
        raise ParameterError(f'--param {name}: a value is given twice in {values!r}')
    return name, vals


def grid_bytes(n_points: int) -> int:
    """Return the memory [B] the results of ``n_points`` points take (BYTES_PER_POINT each)."""
    return n_points * BYTES_PER_POINT


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable), or the physical total as a fallback."""
    try:
        with open('/proc/meminfo') as f:
            for line in f:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES')
    except (ValueError, OSError):
        return 8 << 30


def _fmt_bytes(n: float) -> str:
    for unit in ('B', 'kB', 'MB', 'GB', 'TB', 'PB'):
        if n < 1024 or unit == 'PB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{int(n)} B'
        n /= 1024.0
    return f'{n:.1f} PB'


def check_grid_size(shape: list[tuple[str, int]], memory_limit: int | None = None) -> int:
    """Return the number of points of the grid; a ParameterError naming its size if too big."""
    n = math.prod(k for _, k in shape)
    need = grid_bytes(n)
    limit = int(MAX_MEMORY_FRACTION * available_memory()) if memory_limit is None \
        else int(memory_limit)
    if need > limit:
        dims = ' x '.join(f'{k} {name}' for name, k in shape)
        raise ParameterError(
            f'the grid {dims} = {n:,} points would need about {_fmt_bytes(need)} of memory '
            f'for its results ({BYTES_PER_POINT} B per point), more than the limit '
            f'{_fmt_bytes(limit)} (half the memory available now); refusing: use fewer '
            'values or split the sweep')
    return n


@dataclass
class DesignGrid:
    """The designs (eccentric length x every --param combination) and the speeds."""

    designs: list[Design]
    speeds: list[float]
    axes: list[tuple[str, list[float]]] = field(default_factory=list)
    base: dict[str, float] = field(default_factory=dict)   # single-valued overrides

    @property
    def n_points(self) -> int:
        """The number of (design, speed) points."""
        return len(self.designs) * len(self.speeds)


def build_grid(eccentric_lengths, speeds, params: list[tuple[str, list[float]]] = (),
               base: dict[str, float] | None = None, default_peak: float = 20.0,
               memory_limit: int | None = None) -> DesignGrid:
    """All designs: eccentric lengths (outer) x the --param values (in the order given).

    ``base`` holds single-valued overrides applied to every design. The size is checked
    before anything is built.
    """
    eccentric_lengths = check_sorted([SPECS['eccentric_length'].check('eccentric_length', e)
                                      for e in eccentric_lengths], 'eccentric lengths')
    speeds = check_speeds(list(speeds))
    names = [n for n, _ in params]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ParameterError(f"--param {', '.join(dup)} given more than once; "
                             'give all its values in one list')
    shape = [('eccentric lengths', len(eccentric_lengths))]
    shape += [(f'{n} values', len(v)) for n, v in params]
    shape += [('speeds', len(speeds))]
    check_grid_size(shape, memory_limit)
    base = dict(base or {})
    base_phys = {k: v for k, v in base.items() if k != PEAK}
    designs = []
    combos = list(itertools.product(*[v for _, v in params])) if params else [()]
    for e in eccentric_lengths:
        for combo in combos:
            values = dict(zip(names, combo))
            peak = values.pop(PEAK, base.get(PEAK, default_peak))
            overrides = {**base_phys, **values}
            given = [n for n in ('r_a', 'I_C') if n in overrides]
            if len(given) == 2:
                r_a, I_C, source = overrides['r_a'], overrides['I_C'], 'r_a, I_C given'
            else:
                r_a, I_C, source = mass_properties(e)
                if given:
                    source += f'; {given[0]} given'
            phys = {'r_a': r_a, 'I_C': I_C, **overrides, 'eccentric_length': e}
            p = CasterParams(**phys, case=None if given else table_ii_case(e))
            designs.append(Design(params=p, peak=float(peak),
                                  varied=tuple((n, float(v)) for n, v in zip(names, combo)),
                                  source=source, index=len(designs)))
    return DesignGrid(designs=designs, speeds=speeds, axes=[(n, list(v)) for n, v in params],
                      base=base)


_RES = ParamSpec('m/s', 'resolution of the occurrence speed', 1.0e-4, 1.0)


def check_resolution(res: float) -> float:
    """Return the occurrence speed's resolution [m/s] if in range (else ParameterError)."""
    return _RES.check('resolution', res)
