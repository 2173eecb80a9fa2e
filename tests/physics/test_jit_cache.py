"""The compiled integrator follows edits of model.py (numba's cache alone would not).

numba checks a cached function against its own file only; the integrator has the model's
equations compiled into it. A copy of the package, with the cache of the installed one
(warm: the state a user's edit meets), is imported in fresh interpreters: after a physical
edit of model.py (the fork twice as stiff), the cached integrator must give the edited
answer. That answer is known without a second compilation: the edit doubles K_Ay where the
model uses it (its only use), so the unedited code with the parameter K_Ay doubled computes
the same numbers, bit for bit (a factor of 2 is exact in floating point).
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import caster_sim
import pytest
from caster_sim.physics import integrator
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate

# scheduled first (conftest.py): a cold compile of the integrator (16 s of CPU)
pytestmark = pytest.mark.heavy

K_AY = CasterParams().K_Ay
PROBE = '''
import sys
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
for k in sys.argv[1:]:
    tr = simulate(CasterParams.from_case(1, K_Ay=float(k)), 0.5, duration=0.7)
    print(repr(float(abs(tr.a_lateral).max())))
'''


def _peaks(pkg_root: Path, *k_ay: float) -> list[float]:
    """Peak |a_lateral| of the probe run for each K_Ay, computed by the package copy."""
    env = {k: v for k, v in os.environ.items() if k != 'NUMBA_CACHE_DIR'}
    env['PYTHONPATH'] = str(pkg_root)   # the cache then lives beside the copy's sources
    out = subprocess.run([sys.executable, '-c', PROBE, *map(repr, k_ay)], env=env,
                         check=True, capture_output=True, text=True, cwd=pkg_root)
    return [float(x) for x in out.stdout.split()[-len(k_ay):]]


def test_edited_model_is_recompiled(tmp_path):
    simulate(CasterParams.from_case(1), 0.5, duration=0.1)   # the installed cache is warm
    root = tmp_path / 'pkg'
    shutil.copytree(Path(caster_sim.__file__).parent, root / 'caster_sim',
                    ignore=shutil.ignore_patterns('__pycache__'))
    shutil.copytree(integrator.integrate._cache.cache_path,
                    root / 'caster_sim' / 'physics' / '__pycache__',
                    ignore=shutil.ignore_patterns('*.pyc'))
    original, doubled = _peaks(root, K_AY, 2.0 * K_AY)
    assert abs(doubled - original) > 1e-3 * original   # the edit below is visible

    model = root / 'caster_sim' / 'physics' / 'model.py'
    text = model.read_text()
    edited = text.replace('F_ay = -p[P_KAY] * y_A + F_d', 'F_ay = -2.0 * p[P_KAY] * y_A + F_d')
    assert edited != text
    model.write_text(edited)

    assert _peaks(root, K_AY) == [doubled]
