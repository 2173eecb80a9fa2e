"""On-disk cache of chart points, keyed by a hash of every input of the point.

A point's key is the SHA-256 of a canonical JSON of everything its result depends on: all
physical parameters, the roller speed, the pendulum pulse (or none) and the initial state,
the run length, the shimmy criterion (threshold, ten seconds, window), the solver settings
and the code version (a hash of the source of the physics core, of the criterion and of
the point evaluation, plus the numba and numpy versions). Change any of them and the point
is computed again; keep them and it is read back.

Storage: one directory with one JSON-lines file ``points.jsonl``, one line ``{"k": key,
"r": result}`` per point. The results of a finished chunk are appended with a single
``write`` on the file opened with ``O_APPEND`` and then flushed to disk (``fsync``): a chunk
is either recorded whole or, if the process dies in the middle of that one call, leaves a
torn last line, which the reader skips (two sweeps sharing the directory append whole
chunks, never interleaved ones: Linux serialises ``write`` calls on one file). So an
interrupted sweep keeps every chunk that finished, and the next run with the same inputs
only computes the rest.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from pathlib import Path

import numpy as np

_CODE_MODULES = (
    'caster_sim.physics.params', 'caster_sim.physics.inputs', 'caster_sim.physics.model',
    'caster_sim.physics.integrator', 'caster_sim.physics.simulate', 'caster_sim.physics.shimmy',
    'caster_sim.physics.stability', 'caster_sim.physics.cycle',
    'caster_bench.chart.sweep',
)
_code_version: str | None = None


def code_version() -> str:
    """Hash of the source of everything that computes a point (and the JIT's versions)."""
    global _code_version
    if _code_version is None:
        import numba
        h = hashlib.sha256()
        for name in _CODE_MODULES:
            mod = importlib.import_module(name)
            h.update(name.encode())
            h.update(Path(mod.__file__).read_bytes())
        h.update(f'numba {numba.__version__} numpy {np.__version__}'.encode())
        _code_version = h.hexdigest()[:16]
    return _code_version


def point_key(spec: dict) -> str:
    """SHA-256 of the canonical JSON of ``spec`` (floats written exactly, by repr)."""
    text = json.dumps(spec, sort_keys=True, separators=(',', ':'), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def default_cache_dir() -> Path:
    """Return the chart cache directory: $XDG_CACHE_HOME (or ~/.cache)/caster-bench/chart."""
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'caster-bench' / 'chart'


class ResultCache:
    """Point results on disk (see the module docstring); a dict in memory."""

    def __init__(self, directory: str | os.PathLike):
        self.directory = Path(directory)
        self.directory.mkdir(parents=True, exist_ok=True)
        self._data: dict[str, dict] = {}
        self.torn_lines = 0
        self._needs_newline = False   # the file ends in a torn line: start on a new one
        self._path = self.directory / 'points.jsonl'
        if self._path.exists():
            self._load(self._path)

    def _load(self, path: Path) -> None:
        from caster_sim.user_files import open_regular
        with os.fdopen(open_regular(path, 'the chart cache'), 'rb') as f:
            for line in f:
                if not line.endswith(b'\n'):
                    self.torn_lines += 1   # a write cut off by a crash: that point is lost
                    self._needs_newline = True
                    continue
                try:
                    rec = json.loads(line)
                    self._data[rec['k']] = rec['r']
                except (ValueError, KeyError, TypeError):
                    self.torn_lines += 1   # a write cut off by a crash: that point is lost

    def __len__(self) -> int:
        return len(self._data)

    def __contains__(self, key: str) -> bool:
        return key in self._data

    def get(self, key: str):
        """Return the cached result of ``key``, or None."""
        return self._data.get(key)

    def put_many(self, items: list[tuple[str, dict]]) -> None:
        """Record the results of one finished chunk (one atomic append, then fsync)."""
        if not items:
            return
        blob = ''.join(json.dumps({'k': k, 'r': r}, separators=(',', ':'), allow_nan=False)
                       + '\n' for k, r in items).encode()
        if self._needs_newline:
            blob = b'\n' + blob
        fd = os.open(self._path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            view = memoryview(blob)
            while view:
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)
        self._needs_newline = False
        for k, r in items:
            self._data[k] = r
