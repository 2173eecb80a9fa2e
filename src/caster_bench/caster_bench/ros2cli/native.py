"""A real ROS 2 installation's ``ros2`` wins: finding it and handing the command over.

This ``ros2`` is installed as ``<prefix of caster_bench>/bin/ros2``, which the colcon
workspace puts first on PATH. When a ROS 2 installation is *sourced* in the shell (its
prefix, e.g. ``/opt/ros/jazzy``, is on ``AMENT_PREFIX_PATH``) and has its own
``<prefix>/bin/ros2``, that ros2cli runs the command instead (``exec``, same arguments and
environment): a native install keeps its full ros2cli, this one fills in where there is
none. A ``ros2`` elsewhere on PATH whose installation is not sourced is left alone (it could
not import ros2cli). ``CASTER_BENCH_ROS2=shim`` always runs this one, ``=native`` requires
the other one (exit 2 when there is none).
"""

from __future__ import annotations

import os
from typing import Mapping

ENV_CHOICE = 'CASTER_BENCH_ROS2'
MARKER = b'caster_bench'        # in this ros2's wrapper and in its console script


def _is_ours(path: str) -> bool:
    try:
        with open(path, 'rb') as f:
            return MARKER in f.read(4096)
    except OSError:
        return True     # unreadable: never exec it


def _runnable(path: str) -> bool:
    return os.path.isfile(path) and os.access(path, os.X_OK)


def find_native(env: Mapping[str, str]) -> str | None:
    """Return the ``ros2`` of a sourced ROS 2 installation, if there is one (see module)."""
    prefixes = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    real_prefixes = {os.path.realpath(p) for p in prefixes}
    candidates = [os.path.join(d, 'ros2') for d in env.get('PATH', '').split(os.pathsep) if d]
    candidates += [os.path.join(p, 'bin', 'ros2') for p in prefixes]
    for path in candidates:
        if not _runnable(path) or _is_ours(path):
            continue
        prefix = os.path.dirname(os.path.dirname(os.path.realpath(path)))
        if prefix in real_prefixes or env.get(ENV_CHOICE) == 'native':
            return path
    return None


def choose(env: Mapping[str, str]) -> tuple[str | None, str | None]:
    """Return (path of the ros2 to exec or None for this one, error text or None)."""
    choice = env.get(ENV_CHOICE, '')
    if choice not in ('', 'shim', 'native'):
        return None, (f'ros2: {ENV_CHOICE}={choice!r} is not one of: shim, native '
                      '(or unset: a sourced ROS 2 installation wins)')
    if choice == 'shim':
        return None, None
    path = find_native(env)
    if path is None and choice == 'native':
        return None, (f'ros2: {ENV_CHOICE}=native but no other ros2 is on PATH or in the '
                      'sourced ROS 2 installation (AMENT_PREFIX_PATH)')
    return path, None
