"""A ShimmyWatch fed by hand: samples of numbered writers, acks, states and clocks.

Each simulator (``sim``: 1, 2, ...) numbers its samples itself, as a DDS writer does, and
publishes in real time from its own base time unless told otherwise; every input also
goes into a message log, from which :meth:`Bench.streams` makes what a bag would hold
(for the replay).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from caster_bench.detection.journal import Journal
from caster_bench.detection.replay import AckRecord, Streams
from caster_bench.detection.watch import ShimmyWatch
from caster_sim.ros.contract import encode_verdict, decode_verdict
from caster_sim.ros.runs import RunSplitter

DT = 1.0e-3
BASE = 1.0e6   # the system clock [s] when simulator 1 published its sample stamped 0


class Log:
    """Records the engine's log lines as (level, text)."""

    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def info(self, msg, **kw):
        self.lines.append(('info', msg))

    def warning(self, msg, **kw):
        self.lines.append(('warning', msg))

    def error(self, msg, **kw):
        self.lines.append(('error', msg))

    def text(self) -> str:
        return '\n'.join(m for _, m in self.lines)


def shimmy_accel(t):
    """Return a vibration that stays above the threshold: 5 m/s^2 at 20 Hz."""
    return 5.0 * np.sin(2 * np.pi * 20.0 * np.asarray(t))


def times(t0, t1, dt=DT):
    """Return the sample stamps from t0 to t1 (excluded) at ``dt``."""
    return np.round(np.arange(round(t0 / dt), round(t1 / dt)) * dt, 9)


class Bench:
    """A ShimmyWatch with recorded outputs, a hand-driven steady clock and simulators."""

    def __init__(self, threshold=1.0, duration=0.5, window=0.05, started=0.0,
                 journal=None):
        self.params = dict(threshold=threshold, duration=duration, window=window)
        self.log = Log()
        self.verdicts, self.detected = [], []
        self.now = 100.0                     # steady clock
        self.pub_now = BASE
        self.sim = SimpleNamespace(alive=True, sim_time=None, describe=lambda: 'sim gone')
        self.journal = journal if journal is not None else Journal(None)
        self.w = ShimmyWatch(self.params.__getitem__, self.log, self._verdict,
                             self.detected.append, lambda: None, clock=lambda: self.now,
                             now_pub=lambda: self.pub_now, journal=self.journal,
                             started=started)
        self.w.clock_runs = RunSplitter(strict=False)
        self.seq: dict[tuple[str, int], int] = {}
        self.base = {1: BASE}
        self.log_msgs = []                   # (kind, data, pub) in the order fed

    def _verdict(self, v):
        # through the wire layout, as the node publishes it
        self.verdicts.append(decode_verdict(encode_verdict(v).data))

    def _next(self, topic, sim, n, skip=0):
        k = (topic, sim)
        first = self.seq.get(k, 0) + 1 + skip
        self.seq[k] = first + n - 1
        return np.arange(first, first + n)

    def pub_of(self, t, sim=1):
        return self.base.setdefault(sim, BASE) + np.asarray(t, dtype=float)

    def feed(self, t, a=None, sim=1, skip_seq=0, pub=None, flush=True):
        """Feed samples at stamps ``t`` of simulator ``sim`` (shimmy by default)."""
        t = np.round(np.asarray(t, dtype=float), 9)
        a = shimmy_accel(t) if a is None else np.asarray(a, dtype=float)
        pub = self.pub_of(t, sim) if pub is None else np.asarray(pub, dtype=float)
        seq = self._next('imu', sim, t.size, skip_seq)
        ns = np.rint(t * 1e9).astype(np.int64)
        pub_ns = np.rint(pub * 1e9).astype(np.int64)
        w = self.w
        # the stamp as the node reads it of the bytes (sec + nsec 1e-9)
        w.t_buf.extend((ns // 10**9 + (ns % 10**9) * 1e-9).tolist())
        w.a_buf.extend(a.tolist())
        w.pub_buf.extend(pub_ns.tolist())
        w.seq_buf.extend(seq.tolist())
        w.ns_buf.extend(ns.tolist())
        self.log_msgs.append(('imu', (seq, ns, a, pub_ns), pub_ns))
        self.pub_now = max(self.pub_now, float(pub[-1]))
        self.sim.sim_time = float(t[-1])
        w.heard()
        if flush:
            w.flush()

    def ack(self, t_applied, hit_id, sent=None, sim=1):
        """Acknowledge an applied hit; sent (default) as the stream of ``sim`` reached it."""
        sent = float(self.pub_of(t_applied, sim)) if sent is None else sent
        self.log_msgs.append(('ack', (hit_id, t_applied), round(sent * 1e9)))
        self.pub_now = max(self.pub_now, sent)
        self.w.on_ack(t_applied, hit_id, sent)

    def states(self, t, speed, sim=1, pub=None):
        """Feed /caster/state samples (roller ``speed`` [m/s]) of simulator ``sim``."""
        t = np.round(np.asarray(t, dtype=float), 9)
        speed = np.broadcast_to(np.asarray(speed, dtype=float), t.shape)
        seq = self._next('state', sim, t.size)
        ns = np.rint(t * 1e9).astype(np.int64)
        pub = np.rint((self.pub_of(t, sim) if pub is None else np.asarray(pub)) * 1e9
                      ).astype(np.int64)
        self.log_msgs.append(('state', (seq, ns, speed, pub), pub))
        self.w.on_states(ns, speed, seq, pub)

    def clock(self, t, sim=1, pub=None):
        """Feed a /clock of simulator ``sim`` at time ``t`` [s]."""
        seq = self._next('clock', sim, 1)
        pub = float(self.pub_of(t, sim)) if pub is None else pub
        ns, pub_ns = round(t * 1e9), round(pub * 1e9)
        self.log_msgs.append(('clock', (seq, [ns], [pub_ns]), pub_ns))
        self.w.clock_runs.feed(seq, [ns], [pub_ns])
        self.pub_now = max(self.pub_now, pub)
        self.sim.sim_time = t

    def outcomes(self):
        return [v.outcome for v in self.verdicts]

    def streams(self, params=(1.0, 0.5, 0.05)) -> Streams:
        """Return what a bag recorded beside this detector holds (its verdicts included)."""
        imu = [[], [], [], []]
        state = [[], [], [], []]
        clock = [[], [], []]
        acks = []
        for kind, data, pub in self.log_msgs:
            if kind == 'imu':
                for lst, x in zip(imu, data):
                    lst.extend(np.asarray(x).tolist())
            elif kind == 'state':
                for lst, x in zip(state, data):
                    lst.extend(np.asarray(x).tolist())
            elif kind == 'clock':
                for lst, x in zip(clock, data):
                    lst.extend(np.asarray(x).tolist())
            else:
                acks.append(AckRecord(data[0], data[1], pub, pub, 0.01, 20.0))
        arr = [np.asarray(x, dtype=float if i == 2 else np.int64) for i, x in enumerate(imu)]
        return Streams(arr[0], arr[1], arr[2], arr[3],
                       tuple(np.asarray(x) for x in state), tuple(np.asarray(x) for x in clock),
                       acks, [(v, 0) for v in self.verdicts], [(0, *params)])
