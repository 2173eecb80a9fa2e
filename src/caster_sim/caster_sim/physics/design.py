"""Design variables of a caster: the parameters of CasterParams and two derived ones.

A *design* is a CasterParams (from a case, a sim_node parameter file or ``--set``) plus
values of the derived variables (docs/model.md, "Design variables"):

- ``e``, the eccentric length r_a + r_p [m] **with the test caster's mass properties**: r_a
  and I_C follow it along the fit of Table II (:class:`MassModel`; or the user's own table
  of rows). The plain parameter ``eccentric_length`` moves the contact point only and keeps
  r_a and I_C as they are.
- ``H``, the fork height [m] (test caster 130 to 160 mm): it scales K_Ay by eq. (5) as
  computed by :mod:`caster_sim.physics.fork`, relative to the 150 mm of Table II, so that at
  150 mm K_Ay stays the design's value (Table III's measured 32.4 kN/m by default).

Every function works on floats or numpy arrays (:func:`values`), so that a whole map of
designs is one call of :mod:`caster_sim.physics.hopf`; :func:`params_at` gives one
validated CasterParams for a simulation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import hopf
from .fork import FORK_SPECS, ForkGeometry
from .params import SPECS, TABLE_II, CasterParams, ParameterError, ParamSpec

FORK_HEIGHT_TABLE_II = 0.150          # m: Table II's (and Table III's) fork height
FORK_HEIGHT_TESTED = (0.130, 0.160)   # m: the test caster's range (Table I)
SPEED = 'speed'


@dataclass(frozen=True)
class MassModel:
    """r_a(e) [m] and I_C(e) [kg m^2] from a table of (e, r_a, I_C) rows, e in m.

    Between the rows: the monotone cubic (PCHIP) through them, so every row is reproduced
    exactly and the curve is smooth (C1) in between. Beyond the rows the trends of all rows
    by least squares, joined to the end row: r_a a straight line (the pivot moves along a
    rigid arm: r_a grows linearly, 0.63 m/m for Table II), I_C a parabola (parallel-axis
    theorem: the moving pivot part adds m d^2; the least-squares parabola alone is within
    0.01 % of Table II's seven rows). Values beyond the rows are extrapolations
    (:meth:`extrapolated`).
    """

    rows: tuple[tuple[float, float, float], ...]
    source: str = 'Table II (150 mm fork height)'
    _fit: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import PchipInterpolator
        rows = sorted(self.rows)
        if len(rows) < 3:
            raise ParameterError(f'a mass-property table needs at least 3 rows (e, r_a, I_C), '
                                 f'got {len(rows)}')
        e, r_a, I_C = (np.array(c, dtype=float) for c in zip(*rows))
        if np.any(np.diff(e) <= 0):
            raise ParameterError('the eccentric lengths of a mass-property table must differ '
                                 f'and increase: {", ".join(f"{x:g}" for x in e)}')
        for name, col in (('eccentric_length', e), ('r_a', r_a), ('I_C', I_C)):
            for x in col:
                SPECS[name].check(name, x)
        self._fit.update(e=e, r_a=(PchipInterpolator(e, r_a), r_a,
                                   lambda x: np.polyval(np.polyfit(e, r_a, 1), x)),
                         I_C=(PchipInterpolator(e, I_C), I_C,
                              lambda x: np.polyval(np.polyfit(e, I_C, 2), x)))

    @property
    def span(self) -> tuple[float, float]:
        """Return the eccentric lengths [m] the mass table covers."""
        e = self._fit['e']
        return float(e[0]), float(e[-1])

    def _value(self, which: str, e):
        inside, rows, trend = self._fit[which]
        lo, hi = self.span
        e = np.asarray(e, dtype=float)
        below = rows[0] + trend(e) - trend(lo)
        above = rows[-1] + trend(e) - trend(hi)
        return np.where(e < lo, below, np.where(e > hi, above, inside(np.clip(e, lo, hi))))

    def r_a(self, e):
        """Distance A to C [m] at eccentric length e [m] (class doc)."""
        return self._value('r_a', e)

    def I_C(self, e):
        """Yaw inertia about C [kg m^2] at eccentric length e [m] (class doc)."""
        return self._value('I_C', e)

    def extrapolated(self, e: float) -> bool:
        """Tell whether ``e`` lies outside the mass table."""
        lo, hi = self.span
        return not lo - 1e-12 <= e <= hi + 1e-12


TEST_CASTER = MassModel(tuple(TABLE_II[c] for c in sorted(TABLE_II)))


def load_mass_table(path) -> MassModel:
    """Load a user's mass properties: a CSV with columns eccentric_length, r_a, I_C (SI).

    Read bounded (caster_sim.user_files: a regular UTF-8 file of at most 1 MiB); every
    defect is a ParameterError naming the file, the line and what is wrong.
    """
    import csv

    from caster_sim.user_files import iter_lines
    need = ('eccentric_length', 'r_a', 'I_C')
    what = f'--mass-table {str(path)!r}'
    reader = csv.DictReader(iter_lines(path, '--mass-table', 1 << 20))
    out = []
    try:
        for row in reader:
            try:
                values = tuple(SPECS[k].check(k, row[k]) for k in need)
            except (KeyError, TypeError):
                raise ParameterError(f'{what}, line {reader.line_num}: needs numbers in the '
                                     f'columns {", ".join(need)}') from None
            except ParameterError as exc:
                raise ParameterError(f'{what}, line {reader.line_num}: {exc}') from None
            out.append(values)
    except csv.Error as exc:
        raise ParameterError(f'{what}, line {reader.line_num}: not CSV ({exc})') from None
    return MassModel(tuple(out), source=f'mass table {path}')


@dataclass(frozen=True)
class Variable:
    """A design variable: name, accepted range, and the range of its model.

    Outside ``tested`` the value is an extrapolation of the model it goes through (None: no
    such range).
    """

    name: str
    spec: ParamSpec
    tested: tuple[float, float] | None = None

    def check(self, value) -> float:
        """Return ``value`` checked against the accepted range."""
        return self.spec.check(self.name, value)

    def extrapolated(self, value: float) -> bool:
        """Tell whether ``value`` lies outside the range the model was tested on."""
        return self.tested is not None and not (
            self.tested[0] - 1e-12 <= value <= self.tested[1] + 1e-12)


VARIABLES: dict[str, Variable] = {n: Variable(n, s) for n, s in SPECS.items()}
VARIABLES['e'] = Variable('e', ParamSpec(
    'm', 'eccentric length r_a + r_p with r_a and I_C from the mass-property fit',
    0.0, 0.5, 'Table II fit (docs/model.md)', True), (0.020, 0.050))
VARIABLES['H'] = Variable('H', ParamSpec(
    'm', 'fork height; scales K_Ay by eq. (5) relative to 150 mm', FORK_SPECS['height'].low,
    FORK_SPECS['height'].high, '(5)', True), FORK_HEIGHT_TESTED)
SPEED_VARIABLE = Variable(SPEED, ParamSpec('m/s', 'roller speed', 0.05, 15.0))


def variable(name: str, allow_speed: bool = False) -> Variable:
    """Return the design variable ``name``; a ParameterError naming the known ones if not."""
    if allow_speed and name == SPEED:
        return SPEED_VARIABLE
    if name not in VARIABLES:
        known = ', '.join(list(VARIABLES) + ([SPEED] if allow_speed else []))
        raise ParameterError(f'unknown design variable {name!r}; known: {known}')
    return VARIABLES[name]


def _fork_constants() -> tuple[float, float]:
    """fork.py's eq. (5) terms as K_A,P1 = a / (e H^2), K_P1,P3 = b / H^3 (its formulas)."""
    g = ForkGeometry()
    return g.K_A_P1 * g.eccentric_length * g.height ** 2, g.K_P1_P3 * g.height ** 3


def fork_ratio(H, e):
    """K_Ay(H, e) / K_Ay(150 mm, e) by eq. (5) with fork.py's section [-]."""
    a, b = _fork_constants()
    H, e = np.asarray(H, dtype=float), np.asarray(e, dtype=float)

    def k(h):
        return 1.0 / (e * h * h / a + h ** 3 / b)
    return k(H) / k(FORK_HEIGHT_TABLE_II)


# What a derived variable sets: giving it together with one of these would be ambiguous.
SETS = {'e': ('eccentric_length', 'r_a', 'I_C')}


def check_independent(names) -> None:
    """Raise a ParameterError if the variables ``names`` set the same parameter twice."""
    names = set(names)
    for d, sets in SETS.items():
        clash = [n for n in sets if n in names]
        if d in names and clash:
            raise ParameterError(
                f'{d} sets {", ".join(sets)} through the mass-property fit, so it cannot go '
                f'with {", ".join(clash)}; use eccentric_length to move the contact point with '
                'r_a and I_C held')


@dataclass(frozen=True)
class Design:
    """A caster design: base parameters (K_Ay at 150 mm), derived values, mass model."""

    params: CasterParams
    derived: tuple[tuple[str, float], ...] = ()       # fixed values of e and H
    mass: MassModel = TEST_CASTER
    given: tuple[str, ...] = ()                       # every variable set so far

    def value(self, name: str) -> float:
        """Return the current value of a design variable."""
        d = dict(self.derived)
        if name in d:
            return d[name]
        if name == 'e':
            return self.params.eccentric_length
        if name == 'H':
            return FORK_HEIGHT_TABLE_II
        return getattr(self.params, name)

    def with_values(self, **values) -> 'Design':
        """Return a copy with some variables set (derived ones kept as values)."""
        checked = {n: variable(n).check(v) for n, v in values.items()}
        given = tuple(sorted(set(self.given) | set(checked)))
        check_independent(given)
        raw = {n: v for n, v in checked.items() if n in SPECS}
        derived = dict(self.derived) | {n: v for n, v in checked.items() if n not in SPECS}
        out = Design(self.params.replace(**raw) if raw else self.params,
                     tuple(sorted(derived.items())), self.mass, given)
        out.caster()   # validate now
        return out

    def arrays(self, **vary) -> dict:
        """Return the physical parameters with some variables set to floats or arrays.

        Arrays broadcast; raw parameters first, then e (r_a, I_C from the mass model), then
        H (K_Ay).
        """
        check_independent(set(self.given) | set(vary))
        p = dict(self.params.as_dict())
        vals = dict(self.derived) | vary
        for n, x in vals.items():
            if n in SPECS:
                p[n] = np.asarray(x, dtype=float)
        if 'e' in vals:
            e = np.asarray(vals['e'], dtype=float)
            p['eccentric_length'], p['r_a'], p['I_C'] = e, self.mass.r_a(e), self.mass.I_C(e)
        if 'H' in vals:
            p['K_Ay'] = p['K_Ay'] * fork_ratio(vals['H'], p['eccentric_length'])
        return p

    def caster(self, **values) -> CasterParams:
        """One validated CasterParams with some variables set (scalars)."""
        p = self.arrays(**values)
        try:
            return CasterParams(**{k: float(v) for k, v in p.items()}, case=self._case(values))
        except ParameterError as exc:
            given = ', '.join(f'{n}={v:g}' for n, v in (dict(self.derived) | values).items())
            raise ParameterError(f'{given}: {exc}' if given else str(exc)) from None

    def _case(self, values) -> int | None:
        return self.params.case if not (dict(self.derived) | values) else None

    def on_mass_fit(self) -> bool:
        """Tell whether r_a and I_C are the mass model's at the design's eccentric length."""
        p = self.caster()
        e = p.eccentric_length
        return bool(np.isclose(self.mass.r_a(e), p.r_a, rtol=1e-9)
                    and np.isclose(self.mass.I_C(e), p.I_C, rtol=1e-9))

    def extrapolations(self, **values) -> list[str]:
        """Say what of this design lies outside the models' tested ranges, in words."""
        vals = dict(self.derived) | values
        out = []
        if 'e' in vals and self.mass.extrapolated(vals['e']):
            lo, hi = self.mass.span
            out.append(f'e={vals["e"]:g} m is outside the mass table ({lo:g} to {hi:g} m)')
        if 'H' in vals and VARIABLES['H'].extrapolated(vals['H']):
            out.append(f'H={vals["H"]:g} m is outside the tested fork heights (0.13 to 0.16 m)')
        return out


def read_params_file(path, what: str = '--params') -> dict:
    """Return the ``ros__parameters`` of a sim_node parameter file, as written.

    Its ``/**:`` and ``/caster_sim:`` sections, merged in that order; read bounded
    (caster_sim.user_files: no FIFO, no alias bomb, at most 1 MiB). A file without such a
    section is a ParameterError naming it.
    """
    from caster_sim.user_files import load_yaml_file
    doc = load_yaml_file(path, what)
    found: dict = {}
    if isinstance(doc, dict):
        for section in ('/**', '/caster_sim', 'caster_sim'):
            body = doc.get(section)
            if isinstance(body, dict) and isinstance(body.get('ros__parameters'), dict):
                found.update(body['ros__parameters'])
    if not found:
        raise ParameterError(f'{what} {str(path)!r}: no "/**:" or "/caster_sim:" section with '
                             'ros__parameters (the format of config/defaults.yaml)')
    return found


def load_params_file(path) -> CasterParams:
    """Load the caster of a sim_node parameter file.

    Its ``/**:`` or ``/caster_sim:`` sections (``ros__parameters``): the ``case`` preset,
    then the physical values, each checked (a boolean, a text or a value out of range is a
    ParameterError naming it); other keys (other nodes' parameters) are ignored, as the
    nodes ignore them.
    """
    found = read_params_file(path)
    values = {k: SPECS[k].check(k, v) for k, v in found.items() if k in SPECS}
    if 'case' in found:
        base = CasterParams.from_case(found['case'])
        changed = {k: v for k, v in values.items() if v != getattr(base, k)}
        return base.replace(**changed) if changed else base
    return CasterParams(**values, case=None)


# ----------------------------------------------------------------------- sensitivities

def critical_speed(design: Design, **values) -> float | None:
    """Linear critical speed [m/s] of the design (None: stable over the whole range)."""
    v = float(hopf.critical_speeds(design.arrays(**values)))
    return None if math.isnan(v) else v


@dataclass(frozen=True)
class Sensitivity:
    """d v_crit / d x at the design: per unit of x [m/s per unit] and relative [% per %]."""

    name: str
    value: float
    unit: str
    dv_dx: float
    elasticity: float


def sensitivities(design: Design, names, v_crit: float) -> list[Sensitivity]:
    """Return the derivatives of the Hopf speed by each variable, largest first.

    By implicit differentiation of delta(x, v) = 0: dv/dx = -(d delta/dx) / (d delta/dv),
    each partial by a central difference of the closed-form delta (relative step 1e-6).
    Sorted by |elasticity|.
    """
    base = {n: design.value(n) for n in names}

    def delta(v, **vals):
        return float(hopf.hurwitz(design.arrays(**vals), v)[1])

    hv = 1e-6 * v_crit
    d_dv = (delta(v_crit + hv) - delta(v_crit - hv)) / (2 * hv)
    out = []
    for n in names:
        x = base[n]
        h = 1e-6 * abs(x) if x != 0 else 1e-9
        d_dx = (delta(v_crit, **{n: x + h}) - delta(v_crit, **{n: x - h})) / (2 * h)
        dv = -d_dx / d_dv
        out.append(Sensitivity(n, x, variable(n).spec.unit, dv,
                               dv * x / v_crit if x != 0 else float('nan')))
    return sorted(out, key=lambda s: -abs(s.elasticity) if math.isfinite(s.elasticity)
                  else 0.0)
