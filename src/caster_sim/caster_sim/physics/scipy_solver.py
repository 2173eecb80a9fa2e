"""The same problem solved with scipy's ``solve_ivp``: the baseline and the tight reference.

Used by ``caster-bench perf`` to time the compiled integrator against scipy side by side
and to measure its error against a tight-tolerance solution. The right-hand side is the
compiled model (:func:`caster_sim.physics.model.rhs`) on one smooth branch at a time, so
both solvers integrate exactly the same equations: the rolling and sliding of the wheel and
the slipping and sticking of the swivel friction end on terminal events
(:mod:`caster_sim.physics.switched_ivp`), and the integration is split at the pulse's start
and end, where the input is not smooth.
"""

from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from . import switched_ivp as sw
from .inputs import HalfSinePulse, Profile
from .integrator import pulse_force
from .model import (FRIC_NEG, FRIC_POS, FRIC_STICK, N_OUT, O_M0, P_COUL, SAT_NEG, SAT_POS,
                    SAT_ROLL, outputs, pack, rhs, slip_force_ratio)
from .params import CasterParams
from .simulate import DT_OUT_DEFAULT, Trajectory

_SAT = {sw.ROLL: SAT_ROLL, sw.SLIDE_POS: SAT_POS, sw.SLIDE_NEG: SAT_NEG}
_FRIC = {sw.SLIP_POS: FRIC_POS, sw.SLIP_NEG: FRIC_NEG, sw.STICK: FRIC_STICK}


def solve_with_scipy(params: CasterParams, speed: float, duration: float = 12.0,
                     pulses: Iterable[HalfSinePulse] | None = None,
                     dt_out: float = DT_OUT_DEFAULT, method: str = 'Radau',
                     rtol: float = 1e-6, atol=None, max_step: float = math.inf) -> Trajectory:
    """Integrate with ``scipy.integrate.solve_ivp`` and sample every dt_out.

    ``speed`` is constant here (the benchmark scenario); atol defaults to rtol times the
    typical size of each state (1 mm, 0.1 rad, 0.1 m/s, 10 rad/s).
    Raises RuntimeError where solve_ivp fails.
    """
    pulses = [HalfSinePulse()] if pulses is None else list(pulses)
    p = pack(params)
    pt = np.array([q.t_start for q in pulses], dtype=float)
    pd = np.array([q.duration for q in pulses], dtype=float)
    pp = np.array([q.peak for q in pulses], dtype=float)
    dz = np.empty(4)
    work = np.empty(N_OUT)

    # solve_ivp hands over views of any layout; one (contiguous) layout compiles once
    def f(t, z, sat, fric):
        z = np.ascontiguousarray(z)
        rhs(z, speed, pulse_force(pt, pd, pp, t), 0.0, p, dz, work, _SAT[sat], _FRIC[fric])
        return dz.copy()

    def moment_0(t, z, sat):
        outputs(np.ascontiguousarray(z), speed, pulse_force(pt, pd, pp, t), 0.0, p, work,
                _SAT[sat], False, FRIC_STICK)
        return work[O_M0]

    model = sw.Model(rhs=f, slip_ratio=lambda t, z: slip_force_ratio(np.ascontiguousarray(z),
                                                                     speed, p),
                     moment_0=moment_0, coulomb=float(p[P_COUL]))
    if atol is None:
        atol = rtol * np.array([1e-3, 1e-1, 1e-1, 10.0])
    n = int(math.floor(duration / dt_out + 1e-9))
    t_eval = dt_out * np.arange(1, n + 1)
    cuts = sorted({0.0, duration, *[c for q in pulses for c in (q.t_start, q.t_end)
                                    if 0.0 < c < duration]})
    sol = sw.solve_switched(model, np.zeros(4), t_eval, cuts, method=method, rtol=rtol,
                            atol=atol, max_step=max_step)
    o = np.empty((n, N_OUT))
    for i in range(n):
        outputs(sol.z[i], speed, pulse_force(pt, pd, pp, sol.t[i]), 0.0, p, o[i],
                _SAT[sol.sat[i]], True, _FRIC[sol.fric[i]])
    # no external torque and no damper here: the torque about the swivel axis is 0
    return Trajectory._from_raw(sol.t, sol.z, o, Profile.constant(speed)(sol.t), np.zeros(n))
