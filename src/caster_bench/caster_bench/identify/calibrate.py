"""The caster model fitted to a recorded shimmy: by its frequency, amplitude and waveform.

A shimmy settles into a limit cycle whose phase depends on the hit, not on the caster, so
the record and the model are compared by what does not depend on it, over the last
``window`` seconds of each (the limit cycle; the record of the model has the same length
as the data, with the bench's default hit at 0.5 s):

* the frequency f, refined from the crossing count of :func:`caster_sim.physics.shimmy.
  dominant_frequency` to the one whose Fourier series (``HARMONICS`` terms) fits the
  window best;
* the amplitude |c_1| of the fundamental of that series;
* the waveform: the harmonics c_2 ... c_K with the phase of the fundamental removed
  (c_k e^{-i k arg c_1}), relative to |c_1|.

The mismatch is the vector of relative differences of these features, each divided by
its standard error in the record (the scatter between ``SEGMENTS`` parts of the window,
with floors for a perfectly steady record). The fitted parameters minimise it by
nonlinear least squares (scipy ``least_squares``) in log space (they stay positive);
95 % intervals come from the Jacobian at the solution, scaled by the residual when it is
larger than the standard errors say, and measured with two difference steps: a parameter
whose interval grows with the step is not determined by the record (the slope seen was the
simulation's own numerical noise), and the command says so.

The record must sample the fitted window evenly: a gap there (more than two samples
missing in a row, the detector's rule: caster_bench.coverage), a step that shrinks below
half the median step, or a rate too low for the harmonics is refused with the times. The
model runs as long as the record, but at most ``window`` + MODEL_SETTLE_S seconds (its
limit cycle has long settled by then): a record of an hour costs what one of a minute does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar

from caster_sim.physics import shimmy
from caster_sim.physics.params import SPECS, CasterParams, ParameterError
from caster_sim.physics.simulate import SimulationDiverged, simulate

from .records import RecordError

HARMONICS = 8
SEGMENTS = 4
WINDOW_S = 4.0
FLOORS = {'frequency': 1e-4, 'amplitude': 1e-3, 'waveform': 1e-3}   # relative
Z95 = 1.959963984540054
DIFF_STEP = 3e-3
MISFIT_LIMIT = 25.0        # chi^2 per degree of freedom (5 standard errors rms)
MODEL_SETTLE_S = 56.0      # the model runs at most window + this [s]
DT_RANGE = (1.0e-5, 1.0e-2)   # sample interval of a record [s]: 100 kHz to 100 Hz
CORRELATION_LIMIT = 0.98   # |correlation| of two fitted values beyond which they blur
STEP_CHECK = 10.0          # the Jacobian again with this many times DIFF_STEP ...
STEP_SPREAD = 2.0          # ... an interval widening more than this with it is noise


@dataclass
class Features:
    """Limit-cycle features of a window: f [Hz], c (HARMONICS,) complex [m/s^2]."""

    frequency: float
    c: np.ndarray

    @property
    def amplitude(self) -> float:
        """Return the amplitude of the fundamental [m/s^2]."""
        return float(abs(self.c[0]))

    def waveform(self) -> np.ndarray:
        """Harmonics 2..K, phase of the fundamental removed, relative to |c_1|."""
        k = np.arange(2, self.c.size + 1)
        return self.c[1:] * np.exp(-1j * k * np.angle(self.c[0])) / abs(self.c[0])


def _series(t: np.ndarray, a: np.ndarray, f: float):
    """Least-squares Fourier series of a at frequency f: (coefficients, residual rms)."""
    w = 2.0 * math.pi * f * (t - t[0])
    k = np.arange(1, HARMONICS + 1)
    B = np.column_stack([np.ones_like(t), np.cos(np.outer(w, k)), np.sin(np.outer(w, k))])
    # normal equations: the basis is nearly orthogonal over whole periods, and a 17 x 17
    # solve is a hundred times cheaper than lstsq's SVD of the whole window
    x = np.linalg.solve(B.T @ B, B.T @ a)
    res = a - B @ x
    # a cos + b sin = Re((a - i b) e^{i w}): c = a - i b
    return x[1:HARMONICS + 1] - 1j * x[HARMONICS + 1:], float(np.sqrt(np.mean(res ** 2)))


def features(t: np.ndarray, a: np.ndarray) -> Features | None:
    """Return the limit-cycle features of (t, a), or None without at least 3 periods."""
    f0 = shimmy.dominant_frequency(t, a)
    if not math.isfinite(f0) or f0 * (t[-1] - t[0]) < 3.0:
        return None
    sol = minimize_scalar(lambda f: _series(t, a, f)[1], bounds=(0.98 * f0, 1.02 * f0),
                          method='bounded', options={'xatol': 1e-9 * f0})
    return Features(float(sol.x), _series(t, a, float(sol.x))[0])


def _vector(m: Features, d: Features) -> np.ndarray:
    """Relative differences of model features m from data features d (unweighted)."""
    dw = (m.waveform() - d.waveform())
    return np.concatenate([[m.frequency / d.frequency - 1.0, m.amplitude / d.amplitude - 1.0],
                           dw.real, dw.imag])


@dataclass
class Target:
    """The record's window, its features and their standard errors."""

    t: np.ndarray
    a: np.ndarray
    features: Features
    sigma: np.ndarray
    duration: float
    dt: float

    @property
    def model_duration(self) -> float:
        """How long the model runs [s]: the record's length, at most window + settling."""
        return min(self.duration, float(self.t[-1] - self.t[0]) + MODEL_SETTLE_S)


def target(t: np.ndarray, a: np.ndarray, source: str, window: float = WINDOW_S,
           threshold: float = shimmy.THRESHOLD_MPS2) -> Target:
    """Return the window of the record to fit; RecordError without a sustained shimmy."""
    duration = float(t[-1] - t[0])
    if duration < window + 1.0:
        raise RecordError(f'{source}: the record lasts {duration:.3g} s, too short for a '
                          f'{window:g} s window after a second of settling')
    dt = float(np.median(np.diff(t)))
    if not DT_RANGE[0] <= dt <= DT_RANGE[1]:
        raise RecordError(f'{source}: the samples are {dt:.3g} s apart, outside '
                          f'[{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s (100 Hz to 100 kHz)')
    w = t >= t[-1] - window
    tw, aw = t[w], a[w]
    _check_even(tw, dt, source, window)
    halves = np.array_split(np.arange(tw.size), 2)
    amps = [shimmy.amplitude(aw[i]) for i in halves]
    if min(amps) < threshold:
        raise RecordError(f'{source}: no sustained shimmy in the last {window:g} s (amplitude '
                          f'{min(amps):.3g} m/s^2 < {threshold:g} m/s^2): nothing to calibrate')
    f0 = shimmy.dominant_frequency(tw, aw)
    if math.isfinite(f0) and 2.0 * HARMONICS * f0 * dt >= 1.0:
        raise RecordError(f'{source}: sampled at {1.0 / dt:.4g} Hz, too slowly for '
                          f'{HARMONICS} harmonics of its {f0:.3g} Hz shimmy (at least '
                          f'{2.0 * HARMONICS * f0:.4g} Hz)')
    feat = features(tw, aw)
    if feat is None:
        raise RecordError(f'{source}: fewer than three periods in the last {window:g} s')
    parts = [features(tw[i], aw[i]) for i in np.array_split(np.arange(tw.size), SEGMENTS)]
    parts = [p for p in parts if p is not None]
    if len(parts) >= 2:
        spread = np.array([_vector(p, feat) for p in parts]).std(axis=0, ddof=1)
        sigma = spread / math.sqrt(len(parts))
    else:
        sigma = np.zeros(2 + 2 * (HARMONICS - 1))
    floors = np.array([FLOORS['frequency'], FLOORS['amplitude']]
                      + [FLOORS['waveform']] * (2 * (HARMONICS - 1)))
    return Target(tw, aw, feat, np.maximum(sigma, floors), duration, dt)


def _check_even(tw: np.ndarray, dt: float, source: str, window: float) -> None:
    """Refuse a fitted window with a gap or an uneven time step (module doc)."""
    from ..coverage import first_uncovered
    gap = first_uncovered(tw, float(tw[0]), dt)
    if gap is not None:
        raise RecordError(f'{source}: samples are missing in the fitted last {window:g} s: '
                          f'none from t={tw[gap - 1]:.6g} to t={tw[gap]:.6g} s (the samples are '
                          f'{dt:.3g} s apart); fit a window without the gap (--window)')
    steps = np.diff(tw)
    if steps.size and steps.min() < 0.5 * dt:
        i = int(np.argmin(steps))
        raise RecordError(f'{source}: the time step is not uniform in the fitted last '
                          f'{window:g} s: {steps[i]:.3g} s from t={tw[i]:.6g} s, against '
                          f'{dt:.3g} s elsewhere')


def _model_features(params: CasterParams, speed: float, tgt: Target) -> Features | None:
    try:
        traj = simulate(params, speed, tgt.model_duration, dt_out=tgt.dt)
    except (SimulationDiverged, ParameterError):
        return None
    w = traj.t >= traj.t[-1] - (tgt.t[-1] - tgt.t[0])
    a = traj.a_lateral[w]
    if shimmy.amplitude(a) < 1e-3 * tgt.features.amplitude:
        return None
    return features(traj.t[w], a)


@dataclass
class Calibration:
    """Fitted values and 95 % intervals by name, the mismatch before and after."""

    fitted: dict[str, float]
    ci95: dict[str, list[float]]
    mismatch_before: dict[str, float]
    mismatch_after: dict[str, float]
    start: dict[str, float]
    evaluations: int
    warnings: list[str]
    covariance: dict | None = None    # of the log parameters (:func:`log_covariance`)


def mismatch(m: Features | None, d: Features) -> dict[str, float | None]:
    """Relative frequency and amplitude errors and the rms waveform error."""
    if m is None:
        return {'frequency_rel': None, 'amplitude_rel': None, 'waveform_rms': None,
                'note': 'the model does not shimmy with these values'}
    dw = m.waveform() - d.waveform()
    return {'frequency_rel': m.frequency / d.frequency - 1.0,
            'amplitude_rel': m.amplitude / d.amplitude - 1.0,
            'waveform_rms': float(np.sqrt(np.mean(np.abs(dw) ** 2))),
            'model_frequency_hz': m.frequency, 'record_frequency_hz': d.frequency,
            'model_amplitude_mps2': m.amplitude, 'record_amplitude_mps2': d.amplitude}


def _log_sd(jac: np.ndarray, s2: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Return the log parameters' standard deviations and correlations (None: singular)."""
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return None
    sd = np.sqrt(np.abs(np.diag(cov)))
    return sd, cov / np.outer(sd, sd)


def intervals(jac: np.ndarray, jac_wide: np.ndarray, s2: float, names: list[str]
              ) -> tuple[np.ndarray, list[str]]:
    """Log-space standard deviations of the fitted values and the warnings they call for.

    ``jac`` and ``jac_wide`` are the Jacobians at the solution by central differences of
    DIFF_STEP and STEP_CHECK times that. Along a direction the record determines, both
    measure the same slope; along one it does not, the residual moves only by the
    simulation's own numerical noise, whose difference quotient shrinks as the step grows:
    an interval that widens by more than STEP_SPREAD with the step is that noise, not a
    measurement. The wider of the two intervals is returned.
    """
    fine, wide = _log_sd(jac, s2), _log_sd(jac_wide, s2)
    if fine is None or wide is None:
        return np.full(len(names), np.inf), ['the fitted parameters are not determined by '
                                             'the record']
    warnings = []
    for n, a, b in zip(names, fine[0], wide[0]):
        if b > STEP_SPREAD * a:
            warnings.append(f'{n} is not determined by the record: its 95 % interval widens '
                            f'from +-{100 * Z95 * a:.2g} % to +-{100 * Z95 * b:.2g} % when the '
                            f'difference step grows from {100 * DIFF_STEP:g} % to '
                            f'{100 * STEP_CHECK * DIFF_STEP:g} % (the slope is the '
                            "simulation's numerical noise); fit fewer parameters")
    # noise in the fine Jacobian can hide a degeneracy the wide one shows, and back
    corr = np.where(abs(fine[1]) >= abs(wide[1]), fine[1], wide[1])
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                warnings.append(f'{names[i]} and {names[j]} correlate at '
                                f'{corr[i, j]:+.3f}: the record cannot separate them, '
                                'fit fewer parameters (the intervals are not to be '
                                'trusted)')
    return np.maximum(fine[0], wide[0]), warnings


def log_covariance(jac: np.ndarray, s2: float, sd: np.ndarray, names: list[str]
                   ) -> dict | None:
    """Covariance of the fitted log parameters, as JSON (None where it is singular).

    The correlations of the fine Jacobian (the fit's own), scaled by the standard
    deviations ``sd`` the intervals are made of: ``diag(sd) R diag(sd)``, positive
    semi-definite, and its diagonal is the intervals' (ci95 = value exp(+-1.96 sd)).
    ``{'names': [...], 'space': 'log', 'matrix': [[...]]}``; ``design --uncertain-from``
    reads it.
    """
    fine = _log_sd(jac, s2)
    if fine is None or not np.all(np.isfinite(sd)) or not np.all(np.isfinite(fine[1])):
        return None
    cov = np.outer(sd, sd) * fine[1]
    return {'names': list(names), 'space': 'log',
            'matrix': [[float(x) for x in row] for row in cov]}


def calibrate(tgt: Target, start: CasterParams, speed: float, names: list[str]
              ) -> Calibration:
    """Fit ``names`` of ``start`` so that the model's shimmy at ``speed`` matches ``tgt``."""
    unknown = [n for n in names if n not in SPECS]
    if unknown or not names:
        raise ParameterError(f'--fit {",".join(names)}: unknown name(s) '
                             f'{",".join(unknown) or "(none given)"}; known: {", ".join(SPECS)}')
    p0 = np.array([getattr(start, n) for n in names])
    first = _model_features(start, speed, tgt)
    if first is None:
        raise ParameterError(f'the model does not shimmy at {speed:g} m/s with the start '
                             'values: start closer (--set) or check --case and --speed')
    count = [0]
    big = 1e3 / tgt.sigma    # the penalty of a run without shimmy: far worse than any fit

    def residual(x):
        count[0] += 1
        try:
            params = start.replace(**dict(zip(names, p0 * np.exp(x))))
        except ParameterError:
            return big
        m = _model_features(params, speed, tgt)
        return big if m is None else _vector(m, tgt.features) / tgt.sigma

    # Central differences of 0.3 % in log space: the features of a simulated limit cycle
    # carry numerical noise of about 1e-4 (where the integrator's steps and switches
    # fall), so smaller steps would measure that noise instead of the slope.
    def jacobian(x, step=DIFF_STEP):
        cols = []
        for j in range(x.size):
            h = np.zeros_like(x)
            h[j] = step
            cols.append((residual(x + h) - residual(x - h)) / (2.0 * step))
        return np.column_stack(cols)

    sol = least_squares(residual, np.zeros(len(names)), jac=jacobian, method='trf',
                        xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=50 * len(names))
    dof = max(sol.fun.size - len(names), 1)
    chi2 = float(sol.fun @ sol.fun) / dof
    warnings = []
    if chi2 > MISFIT_LIMIT:
        warnings.append(f'the fit leaves a mismatch {math.sqrt(chi2):.3g} times the scatter of '
                        'the record: a local minimum, or values the model cannot match; '
                        'fit fewer parameters or start closer (--set, --params)')
    sd, more = intervals(sol.jac, jacobian(sol.x, STEP_CHECK * DIFF_STEP), max(1.0, chi2),
                         names)
    warnings += more
    cov = log_covariance(sol.jac, max(1.0, chi2), sd, names)
    values = p0 * np.exp(sol.x)
    fitted = dict(zip(names, (float(v) for v in values)))
    ci = {n: [float(v * math.exp(-Z95 * s)), float(v * math.exp(Z95 * s))]
          for n, v, s in zip(names, values, sd)}
    after = _model_features(start.replace(**fitted), speed, tgt)
    return Calibration(fitted, ci, mismatch(first, tgt.features),
                       mismatch(after, tgt.features),
                       dict(zip(names, (float(v) for v in p0))), count[0], warnings, cov)
