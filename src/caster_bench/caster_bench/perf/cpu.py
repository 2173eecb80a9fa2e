"""CPU time of this process and of an executor's local workers (a shared machine's measure).

Wall time on a machine other jobs share says more about them than about the code; the CPU
seconds the work itself took do not depend on the load. Local worker processes are read
from /proc (Linux): their user + system time so far. A Dask cluster's workers are not
seen from here (None).
"""

from __future__ import annotations

import os
import time

_TICK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


def _proc_cpu(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/stat') as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICK     # utime, stime


def worker_pids(executor) -> list[int] | None:
    """Return the pids of a ProcessExecutor's live workers ([] for none yet, None: not local)."""
    if getattr(executor, 'name', '') == 'serial':
        return []
    pool = getattr(executor, '_pool', None)
    if getattr(executor, 'name', '') != 'processes':
        return None
    return [] if pool is None else [p.pid for p in getattr(pool, '_processes', {}).values()]


class CpuClock:
    """CPU seconds of this process plus its executor's workers, from its start to now.

    Workers started during the measurement count from their own start.
    """

    def __init__(self, executor=None):
        self.executor = executor
        self._t0 = time.process_time()
        self._w0 = time.perf_counter()
        self._base = self._workers()

    def _workers(self) -> dict[int, float] | None:
        pids = worker_pids(self.executor) if self.executor is not None else []
        if pids is None:
            return None
        return {p: c for p in pids if (c := _proc_cpu(p)) is not None}

    def read(self) -> dict:
        """Return the wall time [s] and the CPU time [s] since the start (None if unseen)."""
        now = self._workers()
        own = time.process_time() - self._t0
        if now is None or self._base is None:
            cpu = None
        else:
            cpu = own + sum(c - self._base.get(p, 0.0) for p, c in now.items())
        return {'wall_s': time.perf_counter() - self._w0, 'cpu_s': cpu, 'own_cpu_s': own}
