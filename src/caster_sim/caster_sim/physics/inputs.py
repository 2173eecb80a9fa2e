"""Inputs of the caster model: roller speed, the pendulum's force pulses, swivel torque."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import ParameterError, ParamSpec

PULSE_SPECS = {
    't_start': ParamSpec('s', "time the pendulum's force starts", 0.0, 1.0e7),
    'duration': ParamSpec('s', 'length of the half-sine force pulse', 0.0, 1.0, low_open=True),
    'peak': ParamSpec('N', 'peak lateral force at A (sign = direction along +y)',
                      -1.0e4, 1.0e4),
}


def pulse_force(t0, dur, peak, t):
    """Sum of half-sine pulses peak sin(pi (t - t0)/dur) on (t0, t0 + dur) [N] at time t [s].

    ``t0``, ``dur``, ``peak``: arrays of the pulses' start [s], length [s] and peak [N]
    (the fields of :class:`HalfSinePulse`). Plain Python here; the integrator compiles it.
    """
    f = 0.0
    for i in range(t0.shape[0]):
        if t0[i] < t < t0[i] + dur[i]:
            f += peak[i] * math.sin(math.pi * (t - t0[i]) / dur[i])
    return f


@dataclass(frozen=True)
class HalfSinePulse:
    """Lateral force at the swivel axis A: peak sin(pi (t - t_start)/duration) [N].

    The default is the bench's pendulum hit: 20 N peak, 10 ms long, at t = 0.5 s, +y.
    """

    t_start: float = 0.5      # s
    duration: float = 0.010   # s
    peak: float = 20.0        # N

    def __post_init__(self) -> None:
        for name, spec in PULSE_SPECS.items():
            object.__setattr__(self, name, spec.check(name, getattr(self, name)))

    @property
    def t_end(self) -> float:
        """Return the end of the pulse [s]."""
        return self.t_start + self.duration

    @property
    def impulse(self) -> float:
        """Time integral of the force [N s]: 2 peak duration / pi."""
        return 2.0 * self.peak * self.duration / math.pi


@dataclass(frozen=True)
class Profile:
    """A piecewise-linear function of time given by knots (held constant outside)."""

    t: tuple[float, ...]
    value: tuple[float, ...]

    @classmethod
    def constant(cls, value: float) -> 'Profile':
        """Return a profile that holds ``value`` at all times."""
        return cls((0.0,), (float(value),))

    @classmethod
    def of(cls, x, name: str = 'profile', spec: ParamSpec | None = None) -> 'Profile':
        """Make a Profile of a number, a Profile, or a pair of sequences (times, values).

        With ``spec`` every value is checked against it; errors name ``name``.
        """
        if isinstance(x, Profile):
            profile = x
        elif np.ndim(x) == 0:
            profile = cls.constant(spec.check(name, x) if spec else float(x))
        else:
            try:
                t, v = x
                values = [spec.check(name, b) if spec else float(b) for b in v]
                profile = cls(tuple(float(a) for a in t), tuple(values))
            except (TypeError, ValueError) as exc:
                if isinstance(exc, ParameterError):
                    raise
                raise ParameterError(f'{name} must be a number or (times, values), '
                                     f'got {x!r}') from None
        if spec is not None:
            for value in profile.value:
                spec.check(name, value)
        return profile

    def __post_init__(self) -> None:
        if len(self.t) != len(self.value) or not self.t:
            raise ParameterError(
                f'a profile needs as many times as values and at least one: got {len(self.t)} '
                f'times and {len(self.value)} values')
        if not all(math.isfinite(a) for a in self.t + self.value):
            raise ParameterError(f'a profile holds a non-finite knot: {self.t}, {self.value}')
        if any(b <= a for a, b in zip(self.t, self.t[1:])):
            raise ParameterError(f'profile times must increase strictly: {self.t}')

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the knots (times [s], values) as float arrays for the compiled code."""
        return np.asarray(self.t, dtype=np.float64), np.asarray(self.value, dtype=np.float64)

    def __call__(self, t):
        """Interpolate the profile at t [s] (constant beyond its ends)."""
        return np.interp(t, self.t, self.value)
