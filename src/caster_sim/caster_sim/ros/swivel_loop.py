"""The simulator's side of the swivel control loop: which torque command applies when.

Plain Python (no rclpy), used by the sim node. The control period is a whole number of
Imu samples (:meth:`SwivelLoop.set_imu_rate`). Commands come stamped with the simulated
time of the Imu sample they answer (``/caster/swivel_torque``, caster_sim.ros.contract);
the actuator (:class:`caster_sim.physics.actuator.ActuatorLine`) turns the command held
over each control period into the torque applied about A. Two loop modes:

* ``free_running``: the simulator keeps its wall-clock pacing; the latest accepted command
  applies from the next chunk on. A command stamped before the last accepted one (stale)
  or after the last published sample (from the future) is ignored.
* ``lockstep``: the simulator advances one control period only once the command stamped
  with the period's start (the last published sample) has come; the first period, before
  any sample exists, runs with zero command. With an actuator delay of ``lead`` whole
  control periods or more, a command cannot act before ``lead`` periods have passed, so
  the period waits for the command of the sample ``lead`` periods back instead
  (:meth:`SwivelLoop.set_actuator`): the same torques, exactly, with ``lead`` round trips
  in flight. A command for a stamp that awaits none is ignored. A command that does not
  come within ``command_timeout_s`` of wall time is counted as missed (once per period)
  and the simulator keeps holding: it never skips a period.

Non-finite commands, commands outside the model's torque range (``TORQUE_SPEC``, +-1e3 N m:
a fault such as wrong units, not a saturation to apply) and commands while more than one
publisher is matched are ignored
(rclpy's message info carries no publisher id in Jazzy, so the commands of two
publishers cannot be told apart: none applies until one remains). Every ignored command
is counted by reason. The loop latency is the wall time from publishing a sample to
receiving the command stamped with it.

:meth:`SwivelLoop.advance_free` and :meth:`SwivelLoop.advance_period` run the Simulator
with the applied torque; :meth:`SwivelLoop.diagnostics` gives the loop's /diagnostics
values.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque

import numpy as np

from caster_sim.physics.actuator import TORQUE_SPEC, Actuator, ActuatorLine
from caster_sim.physics.simulate import Simulator, Trajectory

FREE_RUNNING = 'free_running'
LOCKSTEP = 'lockstep'
LOOP_MODES = (FREE_RUNNING, LOCKSTEP)
_LATENCY_CHUNKS = 2000      # published chunks remembered for the latency measurement


class SwivelLoop:
    """Command bookkeeping and the actuator of the sim node (module doc)."""

    def __init__(self, actuator: Actuator, mode: str, control_rate_hz: int,
                 imu_rate_hz: int, command_timeout_s: float):
        if mode not in LOOP_MODES:
            raise ValueError(f'loop_mode={mode!r} is not one of {", ".join(LOOP_MODES)}')
        self.mode = mode
        self.lockstep = mode == LOCKSTEP
        self.control_rate_hz = int(control_rate_hz)
        self.timeout_s = float(command_timeout_s)
        self.ignored: Counter[str] = Counter()
        self.last_reason = ''
        self.accepted = 0
        self.missed = 0
        self.latency_s: list[float] = []      # since the last :meth:`latency_stats`
        self._sent: deque = deque(maxlen=_LATENCY_CHUNKS)
        self.actuator = actuator
        self.set_imu_rate(imu_rate_hz)
        self.reset()

    def set_imu_rate(self, imu_rate_hz: int) -> None:
        """Set the sample rate [Hz]; the actuator restarts.

        A control period is a whole number of samples, those of 1/control_rate_hz rounded down,
        at least one (lockstep: imu_rate_hz equals control_rate_hz, so one).
        """
        if self.lockstep and imu_rate_hz != self.control_rate_hz:
            raise ValueError(f'imu_rate_hz={imu_rate_hz} Hz must equal control_rate_hz='
                             f'{self.control_rate_hz} Hz in loop_mode {self.mode}')
        self.samples_per_period = max(1, int(imu_rate_hz) // self.control_rate_hz)
        self.period_s = self.samples_per_period / imu_rate_hz
        self.set_actuator(self.actuator)

    def reset(self) -> None:
        """Go back to zero command and a fresh actuator.

        The next period runs with zero command (as the first: the samples before are of another
        run).
        """
        self.set_actuator(self.actuator)
        self.command = 0.0
        self.last_stamp_ns = -1
        self._open: deque = deque()     # [stamp_ns, command or None] of samples not yet used
        self._used = 0                  # index of the last sample whose command was used
        self._periods = 0               # lockstep periods run since the reset
        self._last_used = 0.0
        self.waiting_since: float | None = None
        self._missed_this_period = False
        self.applied = 0.0

    def set_actuator(self, actuator: Actuator) -> None:
        """Take new actuator parameters from the next period on (the lag restarts from 0).

        In lockstep, ``lead`` whole control periods of the actuator's delay are taken out
        of the actuator and served by the bookkeeping instead: period j applies the
        command of sample j - lead through an actuator with the rest of the delay, the
        same torques exactly (the delay line starts from zero commands either way), and
        the simulator runs ``lead`` periods ahead of the controller without waiting.
        """
        self.actuator = actuator
        period = self.period_s
        self.lead = int(math.floor(actuator.delay_s / period + 1e-9)) if self.lockstep else 0
        rest = max(0.0, actuator.delay_s - self.lead * period)
        self.line = ActuatorLine(dataclasses.replace(actuator, delay_s=rest), period)

    # -- commands -------------------------------------------------------------------------
    def offer(self, stamp_ns: int, torque: float, t_pub_ns: int, publishers: int,
              wall: float) -> str | None:
        """Take a command; returns why it is ignored (and counts it), None if accepted."""
        reason = self._judge(stamp_ns, torque, t_pub_ns, publishers)
        if reason is not None:
            self.ignored[reason.split(':')[0]] += 1
            self.last_reason = reason
            return reason
        self.accepted += 1
        self.last_stamp_ns = stamp_ns
        self._note_latency(stamp_ns, wall)
        if self.lockstep:
            next(e for e in reversed(self._open) if e[0] == stamp_ns)[1] = float(torque)
        else:
            self.command = float(torque)
        return None

    def _judge(self, stamp_ns, torque, t_pub_ns, publishers) -> str | None:
        s = stamp_ns * 1e-9
        if not math.isfinite(torque):
            return f'non-finite: torque {torque} N m at stamp {s:.6f} s'
        if not TORQUE_SPEC.low <= torque <= TORQUE_SPEC.high:
            return (f'out of range: torque {torque!r} N m at stamp {s:.6f} s outside '
                    f'{TORQUE_SPEC.range_text()}')
        if publishers > 1:
            return (f'publishers: {publishers} publishers on the torque topic, '
                    'commands ignored until one remains')
        if self.lockstep:
            if not self._open or stamp_ns > self._open[-1][0]:
                return f'future: stamp {s:.6f} s is not a published sample yet'
            if not any(e[0] == stamp_ns and e[1] is None for e in reversed(self._open)):
                return (f'stale: stamp {s:.6f} s is not a sample awaiting its command '
                        f'(awaiting {self._open[0][0] * 1e-9:.6f} s on)')
            return None
        if stamp_ns <= self.last_stamp_ns:
            return (f'stale: stamp {s:.6f} s not after the last command '
                    f'{self.last_stamp_ns * 1e-9:.6f} s')
        if stamp_ns > t_pub_ns:
            return (f'future: stamp {s:.6f} s after the last sample '
                    f'{t_pub_ns * 1e-9:.6f} s')
        return None

    # -- free running ---------------------------------------------------------------------
    def free_torques(self, periods: int) -> list[float]:
        """Mean applied torque of each of the next ``periods``, the held command in."""
        out = [self.line.step(self.command) for _ in range(periods)]
        if out:
            self.applied = out[-1]
        return out

    # -- lockstep -------------------------------------------------------------------------
    def _needed(self) -> int:
        """Index of the sample whose command the next period applies (< 1: none)."""
        return self._periods - self.lead

    def ready(self) -> bool:
        """Return True when the next period may run.

        That is when the command it applies has come, or it applies none: before the first
        sample, or a sample already used.
        """
        k = self._needed() - self._used - 1        # its place in the open samples
        return k < 0 or (k < len(self._open) and self._open[k][1] is not None)

    @property
    def awaited_ns(self) -> int | None:
        """The stamp of the sample whose command the next period waits for, or None."""
        k = self._needed() - self._used - 1
        return self._open[k][0] if 0 <= k < len(self._open) and not self.ready() else None

    def take(self) -> float:
        """Return the mean applied torque [N m] of the next period; uses its command."""
        need = self._needed()
        u = 0.0 if need < 1 else self._last_used
        while self._used < need:                # a shorter delay skips commands
            u = self._open.popleft()[1]
            self._used += 1
        self._last_used = u
        self._periods += 1
        self.waiting_since = None
        self._missed_this_period = False
        self.applied = self.line.step(u)
        return self.applied

    def await_stamp(self, stamp_ns: int, wall: float) -> None:
        """Note that sample ``stamp_ns`` went out: its command is awaited from ``wall`` on."""
        self._open.append([stamp_ns, None])
        self.waiting_since = wall

    @property
    def overdue(self) -> bool:
        """True while the awaited command is past its timeout (the simulation holds)."""
        return self._missed_this_period and not self.ready()

    def check_timeout(self, wall: float) -> str | None:
        """Return a missed-command message once per period that waits past the timeout, or None."""
        if (not self.lockstep or self.awaited_ns is None or self.waiting_since is None
                or self._missed_this_period or wall - self.waiting_since < self.timeout_s):
            return None
        self._missed_this_period = True
        self.missed += 1
        return (f'no torque command stamped {self.awaited_ns * 1e-9:.6f} s within '
                f'command_timeout_s={self.timeout_s:g} s: holding the simulation')

    # -- running the simulator ------------------------------------------------------------
    def advance_free(self, sim: Simulator, n: int, v0: float, v1: float):
        """Run ``n`` samples (whole periods) with the held command through the actuator.

        The speed ramps v0 -> v1 [m/s]; runs of equal torque go in one Simulator call. Return
        (trajectory, torque applied at each sample [N m]).
        """
        m = self.samples_per_period
        per_period = self.free_torques(n // m)
        parts, k, count = [], 0, len(per_period)
        while k < count:
            j = k
            while j < count and per_period[j] == per_period[k]:
                j += 1
            sim.torque = per_period[k]
            parts.append(sim.advance((j - k) * m, v0 + (v1 - v0) * k / count,
                                     v0 + (v1 - v0) * j / count))
            if len(parts[-1]) < (j - k) * m:
                break
            k = j
        return Trajectory.concatenate(parts), np.repeat(per_period, m)

    def advance_period(self, sim: Simulator, v0: float, v1: float):
        """One lockstep period with its command (:meth:`take`); (trajectory, torque)."""
        sim.torque = self.take()
        traj = sim.advance(self.samples_per_period, v0, v1)
        return traj, np.full(len(traj), sim.torque)

    # -- reporting -------------------------------------------------------------------------
    def warning(self, recent_ignored: bool) -> str | None:
        """Return the loop's WARN text for /diagnostics, or None."""
        if self.lockstep and self.overdue:
            return f'lockstep holding: {self.missed} missed command(s)'
        if recent_ignored:
            return f'ignored swivel torque command: {self.last_reason}'
        return None

    def diagnostics(self) -> dict[str, str]:
        """Return the loop's /diagnostics values (the latency since the last call)."""
        count, mean, worst = self.latency_stats()
        a = self.actuator
        return {
            'loop_mode': self.mode,
            'control_rate_hz': f'{1.0 / self.period_s:g}',
            'applied_torque_nm': f'{self.applied:.6g}',
            'commands_accepted': str(self.accepted),
            'commands_ignored': str(sum(self.ignored.values())),
            'commands_ignored_by_reason': ', '.join(
                f'{k} {n}' for k, n in sorted(self.ignored.items())),
            'commands_missed': str(self.missed),
            'awaited_stamp_s': ('' if self.awaited_ns is None
                                else f'{self.awaited_ns * 1e-9:.6f}'),
            'loop_latency_count': str(count),
            'loop_latency_mean_s': f'{mean:.6f}',
            'loop_latency_max_s': f'{worst:.6f}',
            'actuator': (f'limit {a.torque_limit_nm:g} N m, bandwidth {a.bandwidth_hz:g} Hz, '
                         f'delay {a.delay_s:g} s'),
        }

    # -- latency --------------------------------------------------------------------------
    def published(self, first_ns: int, last_ns: int, wall: float) -> None:
        """Note that samples stamped first_ns..last_ns went out at wall time ``wall``."""
        self._sent.append((first_ns, last_ns, wall))

    def _note_latency(self, stamp_ns: int, wall: float) -> None:
        for first, last, w in reversed(self._sent):
            if first <= stamp_ns <= last:
                self.latency_s.append(wall - w)
                return
            if last < stamp_ns:
                return

    def latency_stats(self) -> tuple[int, float, float]:
        """(count, mean [s], max [s]) of the loop latencies since the last call."""
        lat, self.latency_s = self.latency_s, []
        if not lat:
            return 0, math.nan, math.nan
        return len(lat), sum(lat) / len(lat), max(lat)
