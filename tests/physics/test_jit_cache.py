"""The compiled integrator follows edits of model.py (numba's cache alone would not).

numba checks a cached function against its own file only; the integrator has the model's
equations compiled into it. A copy of the package is imported in fresh interpreters with a
private NUMBA_CACHE_DIR: after a physical edit of model.py (the fork twice as stiff), the
cached integrator must give the edited answer, the same as a compilation from scratch.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import caster_sim

PROBE = '''
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import simulate
tr = simulate(CasterParams.from_case(1), 0.5, duration=0.7)
print(repr(float(abs(tr.a_lateral).max())))
'''


def _peak(pkg_root: Path, cache: Path) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(pkg_root))
    out = subprocess.run([sys.executable, '-c', PROBE], env=env, check=True,
                         capture_output=True, text=True, cwd=pkg_root)
    return float(out.stdout.strip().splitlines()[-1])


def test_edited_model_is_recompiled(tmp_path):
    root = tmp_path / 'pkg'
    shutil.copytree(Path(caster_sim.__file__).parent, root / 'caster_sim',
                    ignore=shutil.ignore_patterns('__pycache__'))
    cache = tmp_path / 'numba-cache'
    original = _peak(root, cache)
    assert _peak(root, cache) == original  # served from the cache, same answer

    model = root / 'caster_sim' / 'physics' / 'model.py'
    text = model.read_text()
    edited = text.replace('F_ay = -p[P_KAY] * y_A + F_d', 'F_ay = -2.0 * p[P_KAY] * y_A + F_d')
    assert edited != text
    model.write_text(edited)

    after_edit = _peak(root, cache)
    from_scratch = _peak(root, tmp_path / 'fresh-cache')
    assert after_edit == from_scratch
    assert abs(after_edit - original) > 1e-3 * original
