"""The sweep engine: many independent simulate() + judge() points, spread over workers.

A *point* is one offline run of the physics core (:func:`caster_sim.physics.simulate.
simulate`) judged by the paper's ten-second criterion (:func:`caster_sim.physics.shimmy.judge`):
one design at one roller speed, hit by the pendulum from straight running (or started
from a given state with no hit). A *cycle point* (:class:`CycleTask`) asks instead whether
a stable limit cycle exists there (:func:`caster_sim.physics.cycle.find_cycle`): that is
persistence, which the chart's bistable band is made of. Points
are grouped in chunks; a chunk is the unit of work sent to a worker, of caching and of
resuming. Executors: :class:`ProcessExecutor` (local processes, the default, one per core),
:class:`DaskExecutor` (a ``dask.distributed`` cluster) and :class:`SerialExecutor` (this
process). All run the same :func:`evaluate_chunk`, so the results are identical.

Early decision of decaying runs. The criterion is causal: its verdict at time t depends on
the samples up to t only. A run that is expected to decay (below the linear critical
speed) is first simulated for ``SHORT_AFTER_HIT_S`` after the hit; if the criterion already
says *decayed* there, that verdict is the verdict of the full run, exactly: the samples of a
shorter simulate() call are bitwise those of the longer one except the last two steps
(where the solver shares the remaining span), which are cut off (``_SHORT_MARGIN_S``; tested
in tests/chart/test_sweep.py). Otherwise the point is simulated in full, from the start.
Runs that shimmy always run in full (their end state feeds the down-sweep).
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass

from caster_sim.physics import shimmy
from caster_sim.physics.actuator import Actuator, DamperGains
from caster_sim.physics.cycle import H_MAX_CYCLE, after_hit, find_cycle
from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import CasterParams
from caster_sim.physics.simulate import (DT_OUT_DEFAULT, H_MAX_DEFAULT, SimulationDiverged,
                                         simulate)

from .cache import code_version, point_key

SHORT_AFTER_HIT_S = 2.0    # first look at an expected decay: this long after the hit
_SHORT_MARGIN_S = 0.05     # simulated beyond the look and cut off (the solver's last steps)


@dataclass(frozen=True)
class PointTask:
    """One point: design parameters, speed, hit (peak None: no hit, start from z0)."""

    params: tuple[tuple[str, float], ...]   # CasterParams.as_dict() items
    speed: float
    peak: float | None = 20.0
    t_hit: float = 0.5
    pulse_duration: float = 0.010
    z0: tuple[float, float, float, float] | None = None
    duration: float = 12.0
    threshold: float = shimmy.THRESHOLD_MPS2
    expect_decay: bool = False   # scheduling hint only: not part of the key
    damper: tuple[float, float, float, float, float] | None = None   # see damper_of

    @staticmethod
    def damper_of(gains, actuator) -> tuple[float, float, float, float, float] | None:
        """Return the swivel damper in the loop as a task field, or None for none.

        The field is (gain, yaw_gain, torque_limit_nm, bandwidth_hz, delay_s); None when the
        gains are zero (the open loop).
        """
        if gains is None or (gains.gain == 0.0 and gains.yaw_gain == 0.0):
            return None
        return (gains.gain, gains.yaw_gain, actuator.torque_limit_nm, actuator.bandwidth_hz,
                actuator.delay_s)

    @classmethod
    def make(cls, params: CasterParams, speed: float, **kw) -> 'PointTask':
        """Build the task of ``params`` at ``speed`` [m/s] (the rest are fields; z0 a tuple)."""
        if kw.get('z0') is not None:
            kw['z0'] = tuple(float(x) for x in kw['z0'])
        return cls(params=tuple(params.as_dict().items()), speed=float(speed), **kw)

    def caster_params(self) -> CasterParams:
        """Return the CasterParams the task simulates (no Table II case attached)."""
        return CasterParams(**dict(self.params), case=None)

    @property
    def hit_time(self) -> float:
        """When the criterion starts watching: the hit, or t = 0 for a run with no hit."""
        return self.t_hit if self.peak is not None else 0.0

    def key(self) -> str:
        """Return the cache key of the point: all its result depends on, with the code version."""
        spec = {
            'params': dict(self.params), 'speed': self.speed,
            'pulse': None if self.peak is None else {
                't_start': self.t_hit, 'peak': self.peak, 'duration': self.pulse_duration},
            'z0': None if self.z0 is None else list(self.z0),
            'duration': self.duration, 'dt_out': DT_OUT_DEFAULT, 'h_max': H_MAX_DEFAULT,
            'criterion': {'threshold': self.threshold, 'duration': shimmy.DURATION_S,
                          'window': shimmy.WINDOW_S},
            'code': code_version(),
        }
        if self.damper is not None:     # open-loop keys stay as they were
            spec['damper'] = dict(zip(('gain', 'yaw_gain', 'torque_limit_nm', 'bandwidth_hz',
                                       'delay_s'), (repr(x) for x in self.damper)))
        return point_key(spec)


def _finite(x):
    return None if x is None or not math.isfinite(x) else float(x)


def _run(task: PointTask, params: CasterParams, duration: float):
    pulses = [] if task.peak is None else [
        HalfSinePulse(t_start=task.t_hit, peak=task.peak, duration=task.pulse_duration)]
    gains = actuator = None
    if task.damper is not None:
        g, k, lim, bw, tau = task.damper
        gains, actuator = DamperGains(g, k), Actuator(lim, bw, tau)
    return simulate(params, task.speed, duration, pulses=pulses, z0=task.z0, gains=gains,
                    actuator=actuator)


def evaluate_point(task: PointTask) -> dict:
    """simulate() + judge() for one point; a JSON-ready result record.

    ``shimmy``: True/False, None if the run ends before the verdict; ``t_verdict`` [s];
    ``amplitude_mps2``, ``frequency_hz``: the criterion's amplitude and frequency at the
    verdict; ``z_end``: the state at the end of a full run (None for an early decision);
    ``integrated_s``: simulated seconds spent; ``diverged``: the solver's message, if any.
    """
    params = task.caster_params()
    t_hit = task.hit_time
    integrated = 0.0
    try:
        if task.expect_decay:
            t_look = t_hit + SHORT_AFTER_HIT_S
            if t_look + _SHORT_MARGIN_S < task.duration:
                traj = _run(task, params, t_look + _SHORT_MARGIN_S)
                integrated += t_look + _SHORT_MARGIN_S
                keep = traj.t <= t_look + 1e-9
                verdict = shimmy.judge(traj.t[keep], traj.a_lateral[keep], t_hit,
                                       threshold=task.threshold)
                if verdict is not None and not verdict.shimmy:
                    return _record(verdict, None, integrated)
        traj = _run(task, params, task.duration)
        integrated += task.duration
    except SimulationDiverged as exc:
        return {'shimmy': None, 't_verdict': None, 'amplitude_mps2': None,
                'frequency_hz': None, 'z_end': None, 'integrated_s': integrated,
                'diverged': str(exc)}
    verdict = shimmy.judge(traj.t, traj.a_lateral, t_hit, threshold=task.threshold)
    z_end = [float(traj.y_A[-1]), float(traj.theta[-1]), float(traj.y_A_dot[-1]),
             float(traj.theta_dot[-1])]
    return _record(verdict, z_end, integrated)


def _record(verdict, z_end, integrated) -> dict:
    if verdict is None:
        return {'shimmy': None, 't_verdict': None, 'amplitude_mps2': None,
                'frequency_hz': None, 'z_end': z_end, 'integrated_s': integrated}
    return {'shimmy': bool(verdict.shimmy), 't_verdict': float(verdict.t_verdict),
            'amplitude_mps2': _finite(verdict.amplitude),
            'frequency_hz': _finite(verdict.frequency), 'z_end': z_end,
            'integrated_s': integrated}


@dataclass(frozen=True)
class CycleTask:
    """One cycle point: whether a stable limit cycle exists for this design at this speed.

    ``hit`` None: shooting from a developed shimmy (persistence); (peak [N], duration [s]):
    from the state right after that hit on straight running (the hit's fate). ``h_max``:
    the cycle search's largest step [s].
    """

    params: tuple[tuple[str, float], ...]   # CasterParams.as_dict() items
    speed: float
    hit: tuple[float, float] | None = None
    h_max: float = H_MAX_CYCLE

    @classmethod
    def make(cls, params: CasterParams, speed: float, hit=None,
             h_max: float = H_MAX_CYCLE) -> 'CycleTask':
        """Build the cycle task of ``params`` at ``speed`` [m/s], ``hit`` and ``h_max`` [s]."""
        return cls(params=tuple(params.as_dict().items()), speed=float(speed),
                   hit=None if hit is None else (float(hit[0]), float(hit[1])),
                   h_max=float(h_max))

    def key(self) -> str:
        """Return the cache key of the cycle point, with the code version."""
        spec = {'params': dict(self.params), 'speed': self.speed, 'h_max': self.h_max}
        if self.hit is not None:
            spec['hit'] = {'peak': self.hit[0], 'duration': self.hit[1]}
        return point_key({'cycle': spec, 'code': code_version()})


def evaluate_cycle(task: CycleTask) -> dict:
    """find_cycle() for one cycle point; a JSON-ready record.

    ``cycle``: 'stable', 'irregular', 'none', 'departed' or 'undecided'
    (caster_sim.physics.cycle);
    ``amplitude_mps2``, ``frequency_hz``, ``floquet_max``: of the stable cycle, else None;
    ``decay_time_s``: for 'none' (from the start: the end of the hit); ``integrated_s``:
    simulated seconds spent.
    """
    params = CasterParams(**dict(task.params), case=None)
    z0 = None if task.hit is None else after_hit(params, task.speed, *task.hit,
                                                 h_max=task.h_max)
    c = find_cycle(params, task.speed, z0=z0, h_max=task.h_max)
    return {'cycle': c.kind, 'amplitude_mps2': c.amplitude_mps2,
            'frequency_hz': c.frequency_hz, 'floquet_max': c.floquet_max,
            'z_section': None if c.z_section is None else list(c.z_section),
            'decay_time_s': c.decay_time_s, 'integrated_s': c.simulated_s}


def evaluate_chunk(chunk: list[tuple[str, PointTask | CycleTask]]) -> list[tuple[str, dict]]:
    """Evaluate every point of a chunk (the worker's job); return (key, result) pairs."""
    return [(key, evaluate_cycle(task) if isinstance(task, CycleTask) else
             evaluate_point(task)) for key, task in chunk]


def warm_up() -> None:
    """Load (or compile) the JIT-compiled solver in this process: about 1 s once."""
    simulate(CasterParams(), 1.0, 0.01, pulses=[])


def _ignore_sigint(parent: int | None = None) -> None:
    """Set a worker's signals: Ctrl-C is the parent's to handle; the worker dies with it.

    SIGTERM gets its default action again (the parent's handler, inherited through fork,
    would raise in the worker), and on Linux the worker is killed when the parent dies,
    however it dies (SIGKILL too): no worker is left blocked on its queue.
    """
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    if sys.platform.startswith('linux'):
        import ctypes
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)     # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if parent is not None and os.getppid() != parent:   # it died before the prctl
            os._exit(1)


def _worker_init(parent: int | None = None) -> None:
    _ignore_sigint(parent)
    warm_up()


class SweepInterrupted(RuntimeError):
    """A sweep stopped before its end by a failing chunk; what finished is kept."""

    def __init__(self, message: str, done: int, total: int, cause: BaseException | None):
        super().__init__(message)
        self.done, self.total, self.cause = done, total, cause


class SweepStopped(KeyboardInterrupt):
    """A sweep stopped by Ctrl-C or SIGTERM; what finished is kept.

    A KeyboardInterrupt, so every caller's cleanup runs as for Ctrl-C; ``signum`` is the
    signal that stopped it (the exit status is 128 + signum).
    """

    def __init__(self, message: str, done: int, total: int, cause: BaseException):
        super().__init__(message)
        self.done, self.total, self.cause = done, total, cause
        self.signum = getattr(cause, 'signum', 2)        # SIGINT unless told otherwise


# ---------------------------------------------------------------------------- executors

def workers_text(workers: int, kind: str) -> str:
    """Say where the work runs: ``kind`` an executor's ``name``, ``workers`` its count.

    ``2 local worker processes``, ``this process (serial)``, ``3 Dask workers``.
    """
    n = int(workers)
    if kind == 'serial':
        return 'this process (serial)'
    if kind == 'processes':
        return f'{n} local worker process' + ('es' if n != 1 else '')
    if kind == 'dask':
        return f'{n} Dask worker' + ('s' if n != 1 else '')
    return f'{n} {kind} worker' + ('s' if n != 1 else '')


class SerialExecutor:
    """Every chunk in this process, one after the other (for one worker and for tests)."""

    name = 'serial'
    workers = 1

    def run(self, fn, chunks):
        """Yield (chunk index, fn(chunk)) for every chunk, in order."""
        for i, chunk in enumerate(chunks):
            yield i, fn(chunk)

    def close(self, kill: bool = False):
        """Release nothing: this executor holds no workers."""
        pass


class ProcessExecutor:
    """Local worker processes (``concurrent.futures.ProcessPoolExecutor``), one per core.

    The workers are forked from this process after it has loaded the solver, so they start
    in milliseconds with the compiled code in memory; if other threads run here (a Dask
    client, say) forking is unsafe and they are started by a fork server instead, each
    loading the solver once.
    """

    name = 'processes'

    def __init__(self, workers: int | None = None):
        self.workers = max(1, int(workers or os.cpu_count() or 1))
        self._pool = None

    def _ensure(self):
        if self._pool is None:
            import multiprocessing as mp
            if sys.platform.startswith('linux') and threading.active_count() == 1:
                warm_up()
                ctx, init, parent = mp.get_context('fork'), _ignore_sigint, os.getpid()
            else:               # the workers' parent is the fork server
                ctx, init, parent = mp.get_context('forkserver' if sys.platform != 'win32'
                                                   else 'spawn'), _worker_init, None
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=init,
                                             initargs=(parent,))
        return self._pool

    def run(self, fn, chunks):
        """Yield (chunk index, fn(chunk)) as the workers finish; the first failure is raised.

        After a failure the chunks being finished are kept and nothing new is started.
        """
        if not chunks:
            return
        pool = self._ensure()
        futures = {pool.submit(fn, chunk): i for i, chunk in enumerate(chunks)}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                failed = None
                for f in done:
                    if f.exception() is None:
                        yield futures[f], f.result()
                    elif failed is None:
                        failed = f
                if failed is not None:
                    # Keep what the other workers are finishing, start nothing new.
                    for f in pending:
                        f.cancel()
                    for f in pending:
                        if not f.cancelled():
                            try:
                                yield futures[f], f.result()
                            except Exception:
                                pass
                    pending = set()
                    raise failed.exception()
        finally:
            for f in pending:
                f.cancel()

    def close(self, kill: bool = False):
        """Shut the pool down; ``kill`` (Ctrl-C) stops its workers now."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            if kill:
                # Ctrl-C: stop our own workers now (by pid; nothing else is touched).
                procs = list(getattr(pool, '_processes', {}).values())
                pool.shutdown(wait=False, cancel_futures=True)
                for p in procs:
                    if p.is_alive():
                        p.terminate()
                for p in procs:
                    p.join(timeout=5)
            else:
                pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """A ``dask.distributed`` cluster: a scheduler address, or an existing Client."""

    name = 'dask'

    def __init__(self, scheduler):
        from distributed import Client
        if isinstance(scheduler, Client):
            self.client, self._own = scheduler, False
        else:
            self.client, self._own = Client(scheduler, timeout='10s'), True
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get('nthreads', 1) for w in info['workers'].values()))
        self.address = self.client.scheduler.address

    def run(self, fn, chunks):
        """Yield (chunk index, fn(chunk)) as the cluster finishes; the first failure is raised."""
        if not chunks:
            return
        from distributed import as_completed
        futures = [self.client.submit(fn, chunk, pure=False) for chunk in chunks]
        index = {f.key: i for i, f in enumerate(futures)}
        remaining = set(futures)
        try:
            for f in as_completed(futures):
                remaining.discard(f)
                if f.status == 'error':
                    self.client.cancel(list(remaining))
                    f.result()   # raises the worker's exception here
                yield index[f.key], f.result()
        finally:
            if remaining:
                self.client.cancel(list(remaining))

    def close(self, kill: bool = False):
        """Close the Client if this executor opened it."""
        if self._own and self.client is not None:
            self.client.close()
            self.client = None


# ------------------------------------------------------------------------------ progress

class Progress:
    """A small progress bar on stderr: points done, elapsed, time left (no dependency).

    One line per phase of the chart (grid, refine, persistence), counting over all the
    rounds of that phase. On a terminal it redraws the line at most 10 times a second;
    otherwise (a log file) it writes a line every 10 s and one when a phase that took that
    long ends. ``enabled=False`` silences it.
    """

    def __init__(self, stream=None, enabled: bool = True, label: str = 'chart'):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.label = label
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self.total = 0
        self.done = 0
        self.phase = None
        self._t0 = time.perf_counter()
        self._last = time.perf_counter()
        self._drawn = False

    def extend(self, phase: str, n: int) -> None:
        """``n`` more points to do in ``phase`` (a new phase starts a new line)."""
        if phase != self.phase:
            self.close()
            self.phase, self.total, self.done = phase, 0, 0
            self._t0 = self._last = time.perf_counter()
        self.total += n
        self._draw(force=self.tty)

    def add(self, n: int) -> None:
        """Count ``n`` more points done and redraw."""
        self.done += n
        self._draw(force=self.tty and self.done >= self.total)

    def _text(self) -> str:
        el = time.perf_counter() - self._t0
        frac = self.done / self.total if self.total else 1.0
        eta = el * (1 - frac) / frac if frac > 0 else float('nan')
        width = 28
        k = int(round(width * frac))
        eta_s = f'{eta:6.1f} s left' if math.isfinite(eta) else '      ? s left'
        return (f"{self.label} {self.phase:<11} [{'#' * k}{'.' * (width - k)}] "
                f'{self.done}/{self.total} points {el:6.1f} s {eta_s}')

    def _draw(self, force: bool = False) -> None:
        if not self.enabled or self.total <= 0:
            return
        now = time.perf_counter()
        if not force and now - self._last < (0.1 if self.tty else 10.0):
            return
        self._last = now
        if self.tty:
            self.stream.write('\r' + self._text())
        else:
            self.stream.write(self._text() + '\n')
        self._drawn = True
        self.stream.flush()

    def close(self) -> None:
        """End the current line (on a log: a last line if the phase was reported)."""
        if self.enabled and self._drawn:
            self.stream.write('\n' if self.tty else self._text() + '\n')
            self.stream.flush()
        self._drawn = False


# -------------------------------------------------------------------------------- engine

@dataclass
class SweepStats:
    """Counts of one sweep: points asked for, cached, simulated, and the time integrated [s]."""

    points: int = 0          # points asked for (duplicates counted once)
    cached: int = 0          # read from the cache
    simulated: int = 0       # computed now
    integrated_s: float = 0.0


class SweepEngine:
    """Run lists of :class:`PointTask` (or :class:`CycleTask`) through an executor.

    With the cache and the progress display.
    """

    def __init__(self, executor=None, cache=None, progress: Progress | None = None,
                 evaluator=evaluate_chunk, chunks_per_worker: int = 4,
                 min_chunk: int = 1, max_chunk: int = 24):
        self.executor = executor if executor is not None else SerialExecutor()
        self.cache = cache
        self.progress = progress or Progress(enabled=False)
        self.evaluator = evaluator
        self.chunks_per_worker = chunks_per_worker
        self.min_chunk, self.max_chunk = min_chunk, max_chunk
        self.stats: dict[str, SweepStats] = {}
        self.wall: dict[str, float] = {}     # wall time per batch label
        self.tasks_run: list[tuple[str, PointTask]] = []   # (phase, point) computed, in order
        self.results_by_key: dict[str, dict] = {}   # every result this engine returned

    def _chunks(self, items: list) -> list[list]:
        """Guided chunking: large chunks first, shrinking towards the end (load balance).

        The points are interleaved first (every k-th), so a chunk holds cheap and
        expensive points alike.
        """
        n = len(items)
        if n == 0:
            return []
        workers = max(1, getattr(self.executor, 'workers', 1))
        if workers == 1 and isinstance(self.executor, SerialExecutor):
            size = max(self.min_chunk, min(self.max_chunk, n))
            return [items[i:i + size] for i in range(0, n, size)]
        stride = max(1, min(n, workers * self.chunks_per_worker))
        order = [items[i] for s in range(stride) for i in range(s, n, stride)]
        chunks, i = [], 0
        while i < n:
            left = n - i
            size = int(math.ceil(left / (workers * self.chunks_per_worker)))
            size = max(self.min_chunk, min(self.max_chunk, size))
            chunks.append(order[i:i + size])
            i += size
        return chunks

    def run(self, tasks: list[PointTask], phase='points') -> list[dict]:
        """Results of ``tasks`` (same order); cached points are read, the rest computed.

        ``phase`` labels the points for the statistics: one name, or one per task (a batch
        that mixes searches); the wall time goes to the batch's label ``a+b``.
        """
        t0 = time.perf_counter()
        phases = [phase] * len(tasks) if isinstance(phase, str) else list(phase)
        label = '+'.join(dict.fromkeys(phases)) or (phase if isinstance(phase, str) else '')
        keys = [t.key() for t in tasks]
        results: dict[str, dict] = {}
        todo: dict[str, PointTask] = {}
        todo_phase: dict[str, str] = {}
        seen = set()
        for k, t, ph in zip(keys, tasks, phases):
            st = self.stats.setdefault(ph, SweepStats())
            if k in seen:
                continue
            seen.add(k)
            st.points += 1
            hit = self.cache.get(k) if self.cache is not None else None
            if hit is not None:
                results[k] = hit
                st.cached += 1
            else:
                todo[k], todo_phase[k] = t, ph
        chunks = self._chunks(list(todo.items()))
        if todo:
            self.progress.extend(label, len(todo))
        computed = 0
        try:
            for _, out in self.executor.run(self.evaluator, chunks):
                if self.cache is not None:
                    self.cache.put_many(out)
                for k, r in out:
                    results[k] = r
                    st = self.stats[todo_phase[k]]
                    st.simulated += 1
                    st.integrated_s += r.get('integrated_s', 0.0)
                    self.tasks_run.append((todo_phase[k], todo[k]))
                    computed += 1
                self.progress.add(len(out))
        except BaseException as exc:
            self.progress.close()
            done = sum(1 for k in seen if k in results)
            kill = isinstance(exc, KeyboardInterrupt)
            if kill:
                self.executor.close(kill=True)
            what = 'interrupted' if kill else f'stopped by an error in a worker ({exc!r})'
            kept = (f'; the {computed} points computed in it so far are in the cache '
                    f'({self.cache.directory}): run the same command again to resume'
                    if self.cache is not None else '; no cache (--no-cache): nothing kept')
            stop = SweepStopped if kill else SweepInterrupted
            raise stop(f'sweep {what} in phase {label!r} after {done} of {len(seen)} points'
                       f'{kept}', done, len(seen), exc) from exc
        finally:
            self.wall[label] = self.wall.get(label, 0.0) + time.perf_counter() - t0
        self.results_by_key.update(results)
        return [results[k] for k in keys]

    def close(self) -> None:
        """Close the progress display and the executor."""
        self.progress.close()
        self.executor.close()
