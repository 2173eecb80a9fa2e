"""Lint in the suite: flake8 and the docstring checks with ament's configuration.

flake8 (ament_flake8's settings, 99 columns, single quotes; ``.flake8``) must pass on all of
src/, tests/ and scripts/ (``scripts/single_quotes.py`` converts the quotes of merged code).
pydocstyle (ament_pep257's checks plus docstrings on public classes, methods and functions;
``.pydocstyle``, ``tests/.pydocstyle``) must pass on the modules listed in
DOCSTRINGS_CLEAN; the list only grows, until it is the whole tree.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCSTRINGS_CLEAN = [
    'src/caster_bench/caster_bench/analysis',
    'src/caster_bench/caster_bench/bag',
    'src/caster_bench/caster_bench/bench/definition.py',
    'src/caster_bench/caster_bench/bench/processes.py',
    'src/caster_bench/caster_bench/cli/_chart_map.py',
    'src/caster_bench/caster_bench/detection',
    'src/caster_bench/caster_bench/cli/_common.py',
    'src/caster_bench/caster_bench/cli/analyze.py',
    'src/caster_bench/caster_bench/cli/calibrate.py',
    'src/caster_bench/caster_bench/cli/chart.py',
    'src/caster_bench/caster_bench/cli/design.py',
    'src/caster_bench/caster_bench/cli/fire.py',
    'src/caster_bench/caster_bench/cli/identify.py',
    'src/caster_bench/caster_bench/cli/info.py',
    'src/caster_bench/caster_bench/cli/main.py',
    'src/caster_bench/caster_bench/cli/occurrence.py',
    'src/caster_bench/caster_bench/cli/recover.py',
    'src/caster_bench/caster_bench/cli/rig.py',
    'src/caster_bench/caster_bench/cli/run.py',
    'src/caster_bench/caster_bench/cli/simulate.py',
    'src/caster_bench/caster_bench/cli/stability.py',
    'src/caster_bench/caster_bench/experiment',
    'src/caster_bench/caster_bench/figures.py',
    'src/caster_bench/caster_bench/identify',
    'src/caster_bench/caster_bench/nodes/detector_node.py',
    'src/caster_bench/caster_bench/nodes/pendulum_node.py',
    'src/caster_bench/caster_bench/nodes/recorder_node.py',
    'src/caster_bench/caster_bench/nodes/treadmill_node.py',
    'src/caster_bench/caster_bench/perf',
    'src/caster_bench/caster_bench/sample_loss.py',
    'src/caster_sim/caster_sim/physics/design.py',
    'src/caster_sim/caster_sim/physics/fork.py',
    'src/caster_sim/caster_sim/physics/hopf.py',
    'src/caster_sim/caster_sim/physics/inputs.py',
    'src/caster_sim/caster_sim/physics/model.py',
    'src/caster_sim/caster_sim/physics/params.py',
    'src/caster_sim/caster_sim/physics/shimmy.py',
    'src/caster_sim/caster_sim/physics/simulate.py',
    'src/caster_sim/caster_sim/physics/stability.py',
    'src/caster_sim/caster_sim/physics/swivel_rig.py',
    'src/caster_bench/launch',
    'src/caster_sim/caster_sim/ros/__init__.py',
    'src/caster_sim/caster_sim/ros/diagnostics.py',
    'src/caster_sim/caster_sim/ros/ros_params.py',
    'src/caster_sim/caster_sim/ros/sim_watch.py',
    'src/caster_sim/caster_sim/ros/spin.py',
    'scripts/single_quotes.py',
    'tests/bag/test_recorder_engine.py',
    'tests/docs',
    'tests/test_lint.py',
]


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
