"""scipy's ``solve_ivp`` on the smooth branches of the caster model, switching at events.

The model is smooth only piecewise (docs/model.md): the cornering force, eq. (3), rolls
(F_C = K beta) or slides (F_C = +-F_Cmax), and the swivel's Coulomb moment slips either way
or sticks (theta_dot = 0). A general-purpose solver stepping across such a switch loses its
order, and across the Filippov sign of the Coulomb moment it fails outright. Here each
branch is integrated as a smooth system until a terminal event ends it, and the next branch
is chosen by the rules of docs/model.md:

- rolling ends where |K beta| reaches F_Cmax (sliding that way); sliding ends where
  |K beta| falls back below F_Cmax (rolling);
- slipping ends where theta_dot reaches 0: the caster sticks while the other moments about
  the swivel axis, |M_0|, stay within mu_theta N_W, and otherwise slips on the other way;
- sticking ends where |M_0| exceeds mu_theta N_W: it slips towards M_0.

The physics comes from the caller (:class:`Model`), so the same switching serves the
compiled model (:mod:`caster_sim.physics.scipy_solver`) and an independent re-implementation
of the equations (the tests' reference) alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

# Branches of the cornering force and of the swivel's Coulomb moment.
ROLL, SLIDE_POS, SLIDE_NEG = 'roll', 'slide+', 'slide-'
SLIP_POS, SLIP_NEG, STICK = 'slip+', 'slip-', 'stick'
# A sticking caster breaks loose only once |M_0| exceeds the limit by this fraction, so one
# that came to rest exactly at the limit is not released by rounding errors.
_BREAKAWAY_MARGIN = 1e-9
# Switches in a row at one instant that end the integration with an error: the rules above
# never need more than three (roll/slide, slip/stick, and back), so more is a cycle.
_STALL_LIMIT = 20


@dataclass(frozen=True)
class Model:
    """The equations of motion as functions of time t [s] and state z.

    z = [y_A, theta, y_A_dot, theta_dot] (docs/model.md), possibly followed by states of the
    caller's own (e.g. an actuator's lag), which the switching carries along untouched.

    Attributes:
        rhs: (t, z, sat, fric) -> dz/dt on cornering branch ``sat`` and friction branch
            ``fric``; with ``fric`` STICK it must hold theta_dot_dot = 0.
        slip_ratio: (t, z) -> K beta / F_Cmax (|.| >= 1 where F_C saturates, eq. (3)).
        moment_0: (t, z, sat) -> M_0 [N m], the moment about the swivel axis of all but
            the Coulomb friction.
        coulomb: mu_theta N_W [N m]; 0 means no swivel friction (one friction branch).
    """

    rhs: Callable[[float, np.ndarray, str, str], np.ndarray]
    slip_ratio: Callable[[float, np.ndarray], float]
    moment_0: Callable[[float, np.ndarray, str], float]
    coulomb: float


@dataclass(frozen=True)
class Solution:
    """The samples of :func:`solve_switched`.

    Times t (n,) [s], states z (n, m), and the branches sat and fric (object arrays, n) each
    sample was computed on.
    """

    t: np.ndarray
    z: np.ndarray
    sat: np.ndarray
    fric: np.ndarray


def _event(g, direction):
    g.terminal = True
    g.direction = direction
    return g


def _cornering_at(model: Model, t, z) -> str:
    r = model.slip_ratio(t, z)
    return SLIDE_POS if r >= 1.0 else SLIDE_NEG if r <= -1.0 else ROLL


def _friction_at_rest(model: Model, t, z, sat) -> str:
    # The breakaway limit of a sticking caster, margin included: a caster that comes to rest
    # with |M_0| above mu_theta N_W by a rounding error would slip on with a vanishing
    # acceleration, come to rest again at once, and so on for ever (case 4 at 0.8 x its
    # critical speed did: |M_0| = 1.000000000001 mu_theta N_W).
    m0 = model.moment_0(t, z, sat)
    if abs(m0) <= model.coulomb * (1.0 + _BREAKAWAY_MARGIN):
        return STICK
    return SLIP_POS if m0 > 0.0 else SLIP_NEG


def _friction_at(model: Model, t, z, sat) -> str:
    if model.coulomb == 0.0 or z[3] > 0.0:
        return SLIP_POS   # without friction, slipping either way is the same branch
    if z[3] < 0.0:
        return SLIP_NEG
    return _friction_at_rest(model, t, z, sat)


def _switches(model: Model, sat, fric):
    """List the terminal events that end branch (sat, fric), each with the branch that follows.

    Return a list of (event function, (t, z) -> (sat, fric, z)).
    """
    ratio = model.slip_ratio
    out = []
    if sat == ROLL:
        out.append((_event(lambda t, z: ratio(t, z) - 1.0, 1.0),
                    lambda t, z: (SLIDE_POS, fric, z)))
        out.append((_event(lambda t, z: ratio(t, z) + 1.0, -1.0),
                    lambda t, z: (SLIDE_NEG, fric, z)))
    else:
        edge = 1.0 if sat == SLIDE_POS else -1.0
        out.append((_event(lambda t, z: ratio(t, z) - edge, -edge),
                    lambda t, z: (ROLL, fric, z)))
    if model.coulomb == 0.0:
        return out

    def at_rest(t, z):
        z = z.copy()
        z[3] = 0.0
        return sat, _friction_at_rest(model, t, z, sat), z

    def broken_loose(t, z):
        return sat, SLIP_POS if model.moment_0(t, z, sat) > 0.0 else SLIP_NEG, z

    limit = model.coulomb * (1.0 + _BREAKAWAY_MARGIN)
    if fric == STICK:
        out.append((_event(lambda t, z: abs(model.moment_0(t, z, sat)) - limit, 1.0),
                    broken_loose))
    else:
        out.append((_event(lambda t, z: z[3], -1.0 if fric == SLIP_POS else 1.0), at_rest))
    return out


def solve_switched(model: Model, z0, t_out, breaks, method: str = 'Radau',
                   rtol: float = 1e-6, atol=None, max_step: float = np.inf) -> Solution:
    """Integrate ``model`` from z0 at t = breaks[0] to breaks[-1], sampled at ``t_out``.

    ``breaks``: sorted times where the inputs are not smooth (the pulse's start and end,
    speed knots); no solver step crosses one. ``t_out``: sorted sample times in
    (breaks[0], breaks[-1]]. The other arguments go to ``solve_ivp`` for every branch.
    Raises RuntimeError where the solver fails.
    """
    t_out = np.asarray(t_out, dtype=float)
    n = t_out.size
    z = np.array(z0, dtype=float)
    zs = np.empty((n, z.size))
    sats = np.empty(n, dtype=object)
    frics = np.empty(n, dtype=object)
    t0 = breaks[0]
    sat = _cornering_at(model, t0, z)
    fric = _friction_at(model, t0, z, sat)
    if fric == STICK:
        z[3] = 0.0
    for a, b in zip(breaks[:-1], breaks[1:]):
        ta = a
        stalled = 0   # branches in a row that ended where they began
        while ta < b:
            switches = _switches(model, sat, fric)
            sol = solve_ivp(lambda t, y, s=sat, f=fric: model.rhs(t, y, s, f), (ta, b), z,
                            method=method, rtol=rtol, atol=atol, max_step=max_step,
                            events=[g for g, _ in switches], dense_output=True)
            if not sol.success:
                raise RuntimeError(f'solve_ivp failed on [{ta}, {b}] s ({sat}, {fric}): '
                                   f'{sol.message}')
            tb = sol.t[-1]
            here = (t_out > ta) & (t_out <= tb)
            if here.any():
                zs[here] = sol.sol(t_out[here]).T
                sats[here], frics[here] = sat, fric
            z = sol.y[:, -1].copy()
            if sol.status == 1:   # a switch ended the branch
                fired = next(i for i, te in enumerate(sol.t_events) if te.size)
                sat, fric, z = switches[fired][1](tb, z)
            stalled = stalled + 1 if tb <= ta else 0
            if stalled > _STALL_LIMIT:
                raise RuntimeError(f'the branches switch at t={float(tb)!r} s without advancing '
                                   f'({_STALL_LIMIT} switches, now {sat}, {fric})')
            ta = tb
    return Solution(t_out, zs, sats, frics)
