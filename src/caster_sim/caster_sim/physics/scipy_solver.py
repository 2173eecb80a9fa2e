"""The same problem solved with scipy's ``solve_ivp``: the baseline and the tight reference.

Used by ``caster-bench perf`` to time the compiled integrator against scipy side by side
and to measure its error against a tight-tolerance solution. The right-hand side is the
compiled model (:func:`caster_sim.physics.model.rhs`), so both solvers integrate exactly
the same equations; the integration is split at the pulse's start and end, where the
input is not smooth.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np
from scipy.integrate import solve_ivp

from .inputs import HalfSinePulse, Profile
from .integrator import pulse_force
from .model import N_OUT, outputs, pack, rhs
from .params import CasterParams
from .simulate import DT_OUT_DEFAULT, Trajectory


def solve_with_scipy(params: CasterParams, speed: float, duration: float = 12.0,
                     pulses: Iterable[HalfSinePulse] | None = None,
                     dt_out: float = DT_OUT_DEFAULT, method: str = 'Radau',
                     rtol: float = 1e-6, atol=None, max_step: float = math.inf) -> Trajectory:
    """Integrate with ``scipy.integrate.solve_ivp`` and sample every dt_out.

    ``speed`` is constant here (the benchmark scenario); atol defaults to rtol times the
    typical size of each state (1 mm, 0.1 rad, 0.1 m/s, 10 rad/s).
    """
    pulses = [HalfSinePulse()] if pulses is None else list(pulses)
    p = pack(params)
    pt = np.array([q.t_start for q in pulses], dtype=float)
    pd = np.array([q.duration for q in pulses], dtype=float)
    pp = np.array([q.peak for q in pulses], dtype=float)
    dz = np.empty(4)
    work = np.empty(N_OUT)

    def f(t, z):
        rhs(z, speed, pulse_force(pt, pd, pp, t), 0.0, p, dz, work)
        return dz.copy()

    if atol is None:
        atol = rtol * np.array([1e-3, 1e-1, 1e-1, 10.0])
    n = int(math.floor(duration / dt_out + 1e-9))
    t_eval = dt_out * np.arange(1, n + 1)
    cuts = sorted({0.0, duration, *[c for q in pulses for c in (q.t_start, q.t_end)
                                    if 0.0 < c < duration]})
    z = np.zeros(4)
    ts, zs = [], []
    for a, b in zip(cuts[:-1], cuts[1:]):
        te = t_eval[(t_eval > a) & (t_eval <= b)]
        sol = solve_ivp(f, (a, b), z, method=method, rtol=rtol, atol=atol, t_eval=te,
                        max_step=max_step, dense_output=True)
        if not sol.success:
            raise RuntimeError(f'solve_ivp failed on [{a}, {b}] s: {sol.message}')
        z = sol.sol(b)
        ts.append(te)
        zs.append(sol.sol(te).T if te.size else np.empty((0, 4)))
    t = np.concatenate(ts)
    zz = np.concatenate(zs)
    o = np.empty((t.size, N_OUT))
    for i in range(t.size):
        outputs(zz[i], speed, pulse_force(pt, pd, pp, t[i]), 0.0, p, o[i])
    return Trajectory._from_raw(t, zz, o, Profile.constant(speed)(t))
