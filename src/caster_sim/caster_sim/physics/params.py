"""Physical parameters of the caster model, their ranges and the paper's presets.

Symbols follow Ioi et al., "Study on Shimmy Vibrations of Wheeled Casters"
(docs/model.md maps every symbol to the paper's equations). SI units throughout.

Defaults are Table I (mass), Table III (measured parameters) and Table II case 1
(mass properties at the 150 mm fork height). Every value is validated against a
physical range; a bad value raises :class:`ParameterError` naming the value and the
limit, and nothing is changed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field


class ParameterError(ValueError):
    """A parameter value outside its physical range (message names value and limit)."""


def value_text(value) -> str:
    """Return ``value`` for a one-line message: exact (never rounded into a range), short.

    A float as ``%g`` where that is exact, else in full (100.0001, 2147483648); a huge
    integer by its number of digits; a long text clipped.
    """
    if isinstance(value, float):
        short = f'{value:g}'
        if not math.isfinite(value) or float(short) == value:
            return short
        if value.is_integer() and abs(value) < 1e16:
            return str(int(value))
        return repr(value)
    if isinstance(value, bool):
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() > 100:
            return f'<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>'
        return str(value)
    text = repr(value)
    return text if len(text) <= 60 else f'{text[:50]}... ({len(text)} characters)'


@dataclass(frozen=True)
class ParamSpec:
    """What a parameter is: unit, meaning, equation and allowed closed range."""

    unit: str
    description: str
    low: float
    high: float
    equation: str = ''
    low_open: bool = False  # True: the low limit itself is not allowed

    def check(self, name: str, value: float) -> float:
        """Return ``value`` as a float inside the range; ParameterError naming both if not.

        A boolean (YAML ``true``) is not a number; neither is a number beyond the float
        range.
        """
        if isinstance(value, bool):
            raise ParameterError(f'{name}={value_text(value)} is a boolean, not a number; '
                                 f'allowed range {self.range_text()}')
        try:
            x = float(value)
        except (TypeError, ValueError, OverflowError):
            raise ParameterError(f'{name}={value_text(value)} is not a number; allowed range '
                                 f'{self.range_text()}') from None
        if not math.isfinite(x):
            raise ParameterError(f'{name}={x} is not finite; allowed range {self.range_text()}')
        too_low = x <= self.low if self.low_open else x < self.low
        if too_low or x > self.high:
            raise ParameterError(
                f'{name}={value_text(x)}{self._unit_suffix} is outside the allowed range '
                f'{self.range_text()}')
        return x

    def range_text(self) -> str:
        """Return the range as text, e.g. ``(0, 100] kg``."""
        left = '(' if self.low_open else '['
        return f'{left}{value_text(self.low)}, {value_text(self.high)}]{self._unit_suffix}'

    @property
    def _unit_suffix(self) -> str:
        return '' if self.unit == '1' else f' {self.unit}'


# Ranges are physical plausibility limits for a hand-cart caster, wide on purpose:
# they reject typos and nonsense (negative mass, NaN), not unusual designs.
SPECS: dict[str, ParamSpec] = {
    'm_C': ParamSpec('kg', 'mass of caster with wheel', 0.0, 100.0, '(1), Table I', True),
    'I_C': ParamSpec('kg*m^2', 'yaw moment of inertia about the mass centre C',
                     0.0, 1.0, '(1), Table II', True),
    'r_a': ParamSpec('m', 'distance from swivel axis A to mass centre C',
                     0.0, 0.5, '(1), (4), Table II'),
    'eccentric_length': ParamSpec('m', 'trail r_a + r_p from swivel axis A to contact point P',
                                  0.0, 0.5, 'Table II', True),
    'W': ParamSpec('N', 'vertical load on the wheel at P', 0.0, 5000.0, '(1), (3), Table III',
                   True),
    'K_Ay': ParamSpec('N/m', 'equivalent lateral stiffness of the fork at A',
                      0.0, 1.0e9, '(4), (5), Table III', True),
    'c_A': ParamSpec('N*m*s/rad', 'viscous coefficient about the swivel axis',
                     0.0, 100.0, '(1), Table III'),
    'mu_R': ParamSpec('1', 'rolling friction coefficient at P', 0.0, 1.0, '(1), Table III'),
    'mu_theta': ParamSpec('1', 'Coulomb friction coefficient about the swivel axis',
                          0.0, 1.0, '(1), Table III'),
    'l_N': ParamSpec('m', 'friction radius of the swivel bearing, N_W = W * l_N',
                     0.0, 10.0, '(1), decided in docs/model.md'),
    'K': ParamSpec('N/rad', 'cornering power of the wheel', 0.0, 1.0e9, '(3), Table III', True),
    'mu_S': ParamSpec('1', 'friction coefficient limiting the cornering force',
                      0.0, 5.0, '(3), Table III', True),
    'eps_v': ParamSpec('m/s', 'velocity width of the regularised rolling-friction sign',
                       0.0, 1.0, 'docs/model.md', True),
}

# Table II: eccentric length r_a + r_p [m], r_a [m], I_C [kg m^2] at 150 mm fork height.
TABLE_II: dict[int, tuple[float, float, float]] = {
    1: (0.020, 0.00371, 0.0004495),
    2: (0.025, 0.00685, 0.0004511),
    3: (0.030, 0.00999, 0.0004585),
    4: (0.035, 0.01313, 0.0004717),
    5: (0.040, 0.01672, 0.0004908),
    6: (0.045, 0.01941, 0.0005158),
    7: (0.050, 0.02254, 0.0005466),
}

# Roller speeds the model is validated for: 0.05 to 15 m/s.
SPEED_MIN_MPS = 0.05
SPEED_MAX_MPS = 15.0
GRAVITY_MPS2 = 9.80665


@dataclass(frozen=True)
class CasterParams:
    """All physical parameters of the caster model; validated on construction.

    Attributes (unit, where in the paper):
        m_C: mass of the caster with wheel [kg], Table I (709 g).
        I_C: yaw moment of inertia about C [kg m^2], Table II.
        r_a: distance A to C [m], Table II.
        eccentric_length: r_a + r_p, distance A to P [m], Table II.
        W: vertical load on the wheel [N], Table III.
        K_Ay: lateral stiffness at A [N/m], eq. (4), Table III.
        c_A: viscous coefficient about the swivel axis [N m s/rad], eq. (1), Table III.
        mu_R: rolling friction coefficient [-], eq. (1), Table III.
        mu_theta: swivel Coulomb friction coefficient [-], eq. (1), Table III.
        l_N: friction radius of the swivel bearing [m]; N_W = W l_N (docs/model.md).
            mu_theta = 0.00128 is a ball bearing's friction coefficient (moment =
            mu load d/2); 15 mm is the race radius assumed for a 100 mm wheel caster.
        K: cornering power [N/rad], eq. (3), Table III.
        mu_S: cornering friction coefficient [-], F_Cmax = mu_S W, eq. (3), Table III.
        eps_v: regularisation width of sgn(x_C_dot), sgn(y_C_dot) [m/s] (docs/model.md).
    """

    m_C: float = 0.709
    I_C: float = TABLE_II[1][2]
    r_a: float = TABLE_II[1][1]
    eccentric_length: float = TABLE_II[1][0]
    W: float = 57.7
    K_Ay: float = 32400.0
    c_A: float = 0.0139
    mu_R: float = 0.00784
    mu_theta: float = 0.00128
    l_N: float = 0.015
    K: float = 34400.0
    mu_S: float = 0.34
    eps_v: float = 1.0e-3
    case: int | None = field(default=1, compare=False)

    def __post_init__(self) -> None:
        for name, spec in SPECS.items():
            object.__setattr__(self, name, spec.check(name, getattr(self, name)))
        if not self.r_a < self.eccentric_length:
            raise ParameterError(
                f'r_a={self.r_a:g} m must lie inside the eccentric length '
                f'(0 <= r_a < eccentric_length={self.eccentric_length:g} m): '
                'the mass centre C sits between the swivel axis A and the contact point P')

    @property
    def r_p(self) -> float:
        """Distance from C to the contact point P [m], eq. (1): r_p = eccentric_length - r_a."""
        return self.eccentric_length - self.r_a

    @property
    def F_Cmax(self) -> float:
        """Saturation of the cornering force [N], eq. (3): F_Cmax = mu_S W."""
        return self.mu_S * self.W

    @property
    def N_W(self) -> float:
        """Swivel friction moment per unit mu_theta [N m], eq. (1): N_W = W l_N."""
        return self.W * self.l_N

    def replace(self, **changes) -> 'CasterParams':
        """Return a validated copy with some values changed; unknown names are rejected."""
        unknown = sorted(set(changes) - set(SPECS) - {'case'})
        if unknown:
            raise ParameterError(
                f"unknown parameter(s) {', '.join(unknown)}; known: {', '.join(SPECS)}")
        if 'case' not in changes:
            preset = set(changes) & {'r_a', 'I_C', 'eccentric_length'}
            changes['case'] = None if preset else self.case
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Return the physical values by name (without the case label)."""
        return {name: getattr(self, name) for name in SPECS}

    @classmethod
    def from_case(cls, case: int, **overrides) -> 'CasterParams':
        """Table II preset `case` (1 to 7) with Table I/III defaults; overrides win."""
        return cls(**_case_values(case)).replace(**overrides) if overrides else cls(
            **_case_values(case))


def _case_values(case) -> dict:
    try:
        n = None if isinstance(case, bool) else int(case)
    except (TypeError, ValueError):
        n = None
    if n is None or n != case or n not in TABLE_II:
        raise ParameterError(f'case={case!r} is not a Table II case; allowed cases 1 to 7')
    e, r_a, I_C = TABLE_II[n]
    return {'eccentric_length': e, 'r_a': r_a, 'I_C': I_C, 'case': n}


SPEED_SPEC = ParamSpec('m/s', 'roller speed', SPEED_MIN_MPS, SPEED_MAX_MPS)


def check_speed(v: float, name: str = 'speed') -> float:
    """Validate a roller speed [m/s] against the model's validated range 0.05 to 15 m/s."""
    return SPEED_SPEC.check(name, v)
