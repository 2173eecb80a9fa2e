"""The uncertainty a user gives: ``--uncertain``, ``--uncertain-from`` and ``--confidence``.

``--uncertain NAME=MEAN:STD`` (normal; also ``NAME=normal:MEAN:STD``),
``NAME=lognormal:MEDIAN:SD_LOG`` (ln NAME normal, SD_LOG its standard deviation) and
``NAME=uniform:LO:HI``. ``--uncertain-from FILE`` reads the JSON that ``caster-bench
identify --json`` or ``caster-bench calibrate --json`` prints: each 95 % interval is
1.96 standard deviations either side (identify: of the value, a normal; calibrate: of its
logarithm, the fit's space, a lognormal), and the fit's ``covariance`` keeps the
correlations (an older identify file without it: its ``correlation``; without either the
variables are taken as independent, and a note says so). Every bad value is one
ParameterError naming it and its limit.
"""

from __future__ import annotations

import math

import numpy as np

from caster_sim.physics.design import variable
from caster_sim.physics.params import ParameterError, value_text
from caster_sim.user_files import MIB, load_json_file

from .uncertainty import Z95, Normal, Uniform

UNCERTAIN_LIMIT = 1 * MIB     # an identify or calibrate JSON: a few kB
FORMS = 'NAME=MEAN:STD, NAME=normal:MEAN:STD, NAME=lognormal:MEDIAN:SD_LOG or NAME=uniform:LO:HI'


def check_confidence(text) -> float:
    """Return the confidence P, strictly between 0 and 1 (ParameterError otherwise)."""
    try:
        p = float(text)
    except (TypeError, ValueError):
        raise ParameterError(f'--confidence={text!r} is not a number; allowed: strictly '
                             'between 0 and 1') from None
    if not (0.0 < p < 1.0):
        raise ParameterError(f'--confidence={value_text(p)} must lie strictly between 0 and 1 '
                             '(0.95: safe with 95 % probability)')
    return p


def _num(what: str, text: str, label: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ParameterError(f'{what}: {label}={text!r} is not a number') from None
    if not math.isfinite(x):
        raise ParameterError(f'{what}: {label}={x} is not finite')
    return x


def parse_uncertain(text: str):
    """One ``--uncertain`` text -> a :class:`Normal` or :class:`Uniform` (module doc)."""
    what = f'--uncertain {text!r}'
    name, sep, spec = text.partition('=')
    name = name.strip()
    bits = [b.strip() for b in spec.split(':')]
    if not sep or len(bits) not in (2, 3):
        raise ParameterError(f'{what} must be {FORMS}')
    try:
        var = variable(name)
    except ParameterError as exc:
        raise ParameterError(f'{what}: {exc}') from None
    kind = 'normal' if len(bits) == 2 else bits[0]
    if kind not in ('normal', 'lognormal', 'uniform'):
        raise ParameterError(f'{what}: unknown distribution {kind!r}; {FORMS}')
    labels = {'normal': ('MEAN', 'STD'), 'lognormal': ('MEDIAN', 'SD_LOG'),
              'uniform': ('LO', 'HI')}[kind]
    a, b = (_num(what, t, lab) for t, lab in zip(bits[-2:], labels))
    source = f'--uncertain {text}'
    if kind == 'uniform':
        for x, lab in ((a, 'LO'), (b, 'HI')):
            _inside(what, var, x, lab)
        if not b > a:
            raise ParameterError(f'{what}: HI={value_text(b)} must be above LO={value_text(a)}')
        return Uniform(name, a, b, source)
    if not b > 0.0:
        raise ParameterError(f'{what}: {labels[1]}={value_text(b)} must be > 0 (a variable known '
                             'exactly is --set NAME=VALUE)')
    _inside(what, var, a, labels[0])
    if kind == 'lognormal':
        return Normal((name,), (math.log(a),), ((b * b,),), log=True, source=source)
    return Normal((name,), (a,), ((b * b,),), source=source)


def _inside(what: str, var, x: float, label: str) -> None:
    try:
        var.check(x)
    except ParameterError as exc:
        raise ParameterError(f'{what}: {label}: {exc}') from None


def load_uncertain_file(path: str) -> tuple[Normal, list[str]]:
    """Return the distribution of an identify or calibrate JSON file, and notes (module doc)."""
    # bounded: a FIFO, a device, a huge or binary file, NaN or deep nesting is one line
    doc = load_json_file(path, '--uncertain-from', UNCERTAIN_LIMIT)
    if not isinstance(doc, dict):
        doc = {}
    if isinstance(doc.get('fitted'), dict) and isinstance(doc.get('ci95'), dict):
        values, ci, log = doc['fitted'], doc['ci95'], True
        names = list(values)
        kind = 'calibrate'
    elif any(f'{n}_ci95' in doc for n in ('c_A', 'mu_theta')):
        names = ['c_A', 'mu_theta']
        values = {n: doc.get(n) for n in names}
        ci = {n: doc.get(f'{n}_ci95') for n in names}
        log, kind = False, 'identify'
    else:
        raise ParameterError(f'--uncertain-from {path}: no 95 % intervals in it (it takes '
                             'the JSON of caster-bench identify --json or calibrate --json: '
                             'c_A_ci95, mu_theta_ci95, or fitted with ci95)')
    what = f'--uncertain-from {path}'
    if not names:
        raise ParameterError(f'{what}: no fitted values in it')
    mean, sd = [], []
    for n in names:
        try:
            var = variable(n)
        except ParameterError as exc:
            raise ParameterError(f'{what}: {exc}') from None
        x, iv = values.get(n), ci.get(n)
        if not _finite(x):
            raise ParameterError(f'{what}: {n}={x!r} is not a finite number (the fit gave '
                                 'no value)')
        _inside(what, var, float(x), n)
        if not (isinstance(iv, list) and len(iv) == 2 and all(_finite(v) for v in iv)):
            raise ParameterError(f'{what}: the 95 % interval of {n} is {iv!r}, not two finite '
                                 'numbers (the fit gave no interval)')
        lo, hi = (float(v) for v in iv)
        if not lo < float(x) < hi or (log and lo <= 0.0):
            raise ParameterError(f'{what}: the 95 % interval [{value_text(lo)}, '
                                 f'{value_text(hi)}] of {n} does not contain its value '
                                 f'{value_text(float(x))}'
                                 + (' with both ends > 0' if log else ''))
        if log:
            mean.append(math.log(float(x)))
            sd.append(max(math.log(hi / float(x)), math.log(float(x) / lo)) / Z95)
        else:
            mean.append(float(x))
            sd.append(max(hi - float(x), float(x) - lo) / Z95)
    notes = [f'{path}: the fit warned: {w}' for w in doc.get('warnings') or []
             if isinstance(w, str)]
    corr = _correlation(doc, names, log, what, notes, kind)
    sd_a = np.array(sd)
    cov = np.outer(sd_a, sd_a) * corr
    source = f'--uncertain-from {path} ({kind})'
    return Normal(tuple(names), tuple(mean), tuple(tuple(float(c) for c in row) for row in cov),
                  log=log, source=source), notes


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _correlation(doc: dict, names: list[str], log: bool, what: str, notes: list[str],
                 kind: str) -> np.ndarray:
    """Return the correlation matrix of the file's variables (module doc)."""
    k = len(names)
    cov = doc.get('covariance')
    if isinstance(cov, dict):
        space = 'log' if log else 'linear'
        m = cov.get('matrix')
        if cov.get('names') != names or cov.get('space') != space or not (
                isinstance(m, list) and len(m) == k and all(
                    isinstance(r, list) and len(r) == k and all(_finite(x) for x in r)
                    for r in m)):
            raise ParameterError(f'{what}: its covariance is not a {k} x {k} matrix of finite '
                                 f'numbers over {", ".join(names)} in {space} space')
        c = np.array(m, dtype=float)
        sd = np.sqrt(np.clip(np.diag(c), 0.0, None))
        if not np.allclose(c, c.T, rtol=1e-9, atol=0.0) or np.any(sd <= 0.0):
            raise ParameterError(f'{what}: its covariance is not symmetric with positive '
                                 'variances')
        r = c / np.outer(sd, sd)
        if np.linalg.eigvalsh(r).min() < -1e-9:
            raise ParameterError(f'{what}: its covariance is not positive semi-definite')
        return np.clip(r, -1.0, 1.0)
    r = np.eye(k)
    if kind == 'identify' and _finite(doc.get('correlation')):
        rho = float(doc['correlation'])
        if abs(rho) > 1.0:
            raise ParameterError(f'{what}: correlation={value_text(rho)} must lie in [-1, 1]')
        r[0, 1] = r[1, 0] = rho
    elif k > 1:
        notes.append(f'{what}: no covariance in the file: {", ".join(names)} taken as '
                     'independent')
    return r
