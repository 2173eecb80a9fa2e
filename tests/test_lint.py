"""Lint in the suite: flake8 and the docstring checks with ament's configuration.

flake8 (ament_flake8's settings, 99 columns, single quotes; ``.flake8``) must pass on all of
src/, tests/ and scripts/ (``scripts/single_quotes.py`` converts the quotes of merged code).
pydocstyle (ament_pep257's checks plus docstrings on public classes, methods and functions;
``.pydocstyle``, ``tests/.pydocstyle``) must pass on the same tree (DOCSTRINGS_CLEAN).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCSTRINGS_CLEAN = ['src', 'tests', 'scripts', 'conftest.py']


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def test_flake8_passes_on_src_and_tests():
    r = _run('flake8', 'src', 'tests', 'scripts', 'conftest.py')
    assert r.returncode == 0, r.stdout[-20000:] + r.stderr[-2000:]


def test_docstrings_pass_ament_pep257_where_cleaned():
    r = _run('pydocstyle', *DOCSTRINGS_CLEAN)
    assert r.returncode == 0, r.stdout[-20000:] + r.stderr[-2000:]


def test_license_is_the_one_package_xml_names():
    text = (ROOT / 'LICENSE').read_text()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    for pkg in ('caster_sim', 'caster_bench'):
        assert '<license>Apache-2.0</license>' in (ROOT / 'src' / pkg / 'package.xml').read_text()
