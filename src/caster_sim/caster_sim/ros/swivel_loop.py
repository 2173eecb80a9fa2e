"""The simulator's side of the swivel control loop: which torque command applies when.

Plain Python (no rclpy), used by the sim node. Commands come stamped with the simulated
time of the Imu sample they answer (``/caster/swivel_torque``, caster_sim.ros.contract).
The control period is a whole number of Imu samples (:meth:`SwivelLoop.set_imu_rate`);
the actuator (:class:`caster_sim.physics.actuator.ActuatorLine`) turns the command held
over each period into the torque applied about A.

**The loop delay.** A command stamped s acts from simulated time s + ``loop_delay_s``
(declared, default one Imu sample at the default rate), then through the actuator (its
own ``delay_s``, lag and limit). So the period that starts at T applies the latest
command stamped at or before T - ``lead`` periods, ``lead`` = the whole periods of
``loop_delay_s + delay_s``; the rest of that delay is the actuator line's. The period
waits for that command (the simulation holds, as a real-time loop would not, but as a
simulated one must to keep its stated delay), unless a command stamped later has come
(the controller skipped that sample). The torques do not depend on when commands arrive
(wall-clock jitter, the real-time factor, the machine's load): only the pace does.

Two loop modes, the same delay:

* ``free_running``: the simulator keeps its wall-clock pacing. It holds for commands only
  while a controller is on the loop (:meth:`SwivelLoop.engage`; the node decides when one
  is: a single publisher on the torque topic whose node subscribes the Imu), and for
  samples published after it joined. A command that does not come within
  ``command_timeout_s`` of wall time is missed: the simulation goes on with the command
  held and holds no more until the controller answers again. Commands that come after the
  period that should have applied them ran are late: they apply from the next period.
  While the torque topic has no single publisher (no controller, one that left, two at
  once) the command is zero, and nothing is awaited.
* ``lockstep``: the node starts the simulation only once a controller is there; every
  period waits for its command for as long as it takes (past ``command_timeout_s`` it is
  counted missed, once per period, and the simulator keeps holding: it never skips).

Always ignored (and counted by reason): non-finite commands, commands outside the model's
torque range (``TORQUE_SPEC``, +-1e3 N m: a fault such as wrong units, not a saturation to
apply), stale ones (stamped at or
before the last accepted command or the start of the run; ``reset``: those still in flight
for the samples before a reset, expected and not warned about), ones from the future
(stamped after the last published sample), and commands while more than one publisher is
matched
(rclpy's message info carries no publisher id in Jazzy, so the commands of two publishers
cannot be told apart). The loop latency is the wall time from publishing a sample to
receiving the command stamped with it; the measured loop delay is the simulated time from
a command's stamp to the last sample published when it came.

:meth:`SwivelLoop.plan` gives the torques of the periods that may run now and
:meth:`SwivelLoop.advance` runs them on the Simulator; :meth:`SwivelLoop.diagnostics` gives
the loop's /diagnostics values.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, deque

import numpy as np

from caster_sim.physics.actuator import (DELAY_MIN_S, LOOP_DELAY_DEFAULT_S, TORQUE_SPEC,
                                         Actuator, ActuatorLine)
from caster_sim.physics.simulate import Simulator, Trajectory

FREE_RUNNING = 'free_running'
LOCKSTEP = 'lockstep'
LOOP_MODES = (FREE_RUNNING, LOCKSTEP)
WARN_FOR_S = 5.0            # wall time the loop stays WARN after a late or missed command
_LATENCY_CHUNKS = 2000      # published chunks remembered for the latency measurement
_BEFORE = -1                # a threshold before the first sample of the run: nothing applies
_UNPUBLISHED = None         # a threshold whose sample is not published yet


class SwivelLoop:
    """Command bookkeeping and the actuator of the sim node (module doc)."""

    def __init__(self, actuator: Actuator, mode: str, control_rate_hz: int,
                 imu_rate_hz: int, command_timeout_s: float,
                 loop_delay_s: float = LOOP_DELAY_DEFAULT_S):
        if mode not in LOOP_MODES:
            raise ValueError(f'loop_mode={mode!r} is not one of {", ".join(LOOP_MODES)}')
        self.mode = mode
        self.lockstep = mode == LOCKSTEP
        self.control_rate_hz = int(control_rate_hz)
        self.timeout_s = float(command_timeout_s)
        self.loop_delay_s = float(loop_delay_s)
        self.ignored: Counter[str] = Counter()
        self.last_reason = ''
        self.accepted = self.missed = self.late = 0
        self.latency_s: list[float] = []      # wall, since the last :meth:`diagnostics`
        self.delay_ns: list[int] = []         # simulated, since the last :meth:`diagnostics`
        self.held_s = 0.0                     # wall time held, since the last diagnostics
        self._sent: deque = deque(maxlen=_LATENCY_CHUNKS)
        self.engaged = self.lockstep          # lockstep: the node holds its start instead
        self.silent = False                   # free running: the controller missed one
        self._sources = 0                     # publishers on the torque topic, last seen
        self._await_from = -1                 # samples stamped after this are awaited
        self._event_wall = -math.inf
        self._event = ''
        self.actuator = actuator
        self._starts: deque = deque()
        self._runs = 0                        # runs started (each reset starts one)
        self.set_imu_rate(imu_rate_hz)
        self.reset(0)

    # -- configuration --------------------------------------------------------------------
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

    def set_loop_delay(self, loop_delay_s: float) -> None:
        """Declare a new loop delay [s] from the next period on (the lag restarts from 0)."""
        self.loop_delay_s = float(loop_delay_s)
        self.set_actuator(self.actuator)

    def set_actuator(self, actuator: Actuator) -> None:
        """Take new actuator parameters from the next period on (the lag restarts from 0).

        ``lead`` whole control periods of the delay (loop_delay_s + the actuator's delay_s)
        are served by waiting for an older command; the actuator line gets the rest. The
        same torques exactly (the delay line starts from zero commands either way), and the
        simulator runs ``lead`` periods ahead of the controller without waiting.
        """
        self.actuator = actuator
        delay = self.loop_delay_s + actuator.delay_s
        self.lead = int(math.floor(delay / self.period_s + 1e-9))
        rest = max(0.0, delay - self.lead * self.period_s)
        if rest < DELAY_MIN_S:   # below the shortest delay modelled: none (under 10 us off)
            rest = 0.0
        self.line = ActuatorLine(dataclasses.replace(actuator, delay_s=rest), self.period_s)
        self._starts = deque(self._starts, maxlen=self.lead + 2)

    def reset(self, t0_ns: int) -> None:
        """Start a new run at ``t0_ns``: zero command, a fresh actuator.

        The samples before are of another run: their commands are stale, and the first
        ``lead`` + 1 periods apply zero (no sample of the run lies that far back).
        """
        self.set_actuator(self.actuator)
        self._runs += 1
        self._starts.clear()
        self._commands: deque = deque()     # (stamp_ns, torque) accepted, not yet in force
        self.command = 0.0                  # the command in force
        self.applied = 0.0
        self._floor_ns = int(t0_ns)
        self.last_stamp_ns = self._floor_ns
        self._through_ns = self._floor_ns   # commands up to here acted in a period run
        self._await_from = max(self._await_from, self._floor_ns)
        self._hold_since: float | None = None
        self._missed_now = False

    # -- the controller -------------------------------------------------------------------
    @property
    def wants_controller(self) -> bool:
        """True when free running waits for a controller to join (:meth:`engage`)."""
        return not (self.lockstep or self.engaged or self.silent)

    def engage(self, t_pub_ns: int) -> None:
        """Put a controller on the loop: the samples published after ``t_pub_ns`` are awaited."""
        self.engaged, self.silent = True, False
        self._await_from = max(int(t_pub_ns), self._floor_ns)

    def sources(self, publishers: int, t_pub_ns: int) -> None:
        """Note the publishers now on the torque topic (free running: a change disengages).

        When the single publisher leaves or a second comes, the command becomes zero from
        the last published sample on (it acts ``loop_delay_s`` later, as any command).
        """
        was, self._sources = self._sources, int(publishers)
        if self.lockstep or publishers == was:
            return
        self.engaged = self.silent = False
        self._hold_since, self._missed_now = None, False
        if was == 1:
            self.last_stamp_ns = max(int(t_pub_ns), self.last_stamp_ns + 1)
            self._commands.append((self.last_stamp_ns, 0.0))

    # -- commands -------------------------------------------------------------------------
    def offer(self, stamp_ns: int, torque: float, t_pub_ns: int, publishers: int,
              wall: float) -> str | None:
        """Take a command; returns why it is ignored (and counts it), None if accepted."""
        reason = self._judge(stamp_ns, torque, t_pub_ns, publishers)
        if reason is not None:
            self.ignored[reason.split(':')[0]] += 1
            if not reason.startswith('reset'):
                self.last_reason = reason
            return reason
        self.accepted += 1
        self.last_stamp_ns = stamp_ns
        self._commands.append((stamp_ns, float(torque)))
        self._note_latency(stamp_ns, wall)
        self.delay_ns.append(t_pub_ns - stamp_ns)
        if stamp_ns <= self._through_ns:    # the period that should have applied it ran
            self.late += 1
            if stamp_ns > self._await_from and (self.engaged or self.silent):
                self._note_event(
                    f'torque command stamped {stamp_ns * 1e-9:.6f} s came '
                    f'{(t_pub_ns - stamp_ns) * 1e-9:.6f} s (simulated) after its sample, later '
                    f'than loop_delay_s={self.loop_delay_s:g} s: applied from the next period',
                    wall)
        if self.silent:                     # the controller answers again
            self.engage(t_pub_ns)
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
        if stamp_ns <= self._floor_ns and self._runs > 1:
            return (f'reset: stamp {s:.6f} s answers a sample of the run before the reset at '
                    f'{self._floor_ns * 1e-9:.6f} s')
        if stamp_ns <= self.last_stamp_ns:
            after = ('the last command' if self.last_stamp_ns > self._floor_ns
                     else 'the start of the run')
            return f'stale: stamp {s:.6f} s not after {after} {self.last_stamp_ns * 1e-9:.6f} s'
        if stamp_ns > t_pub_ns:
            return (f'future: stamp {s:.6f} s after the last sample '
                    f'{t_pub_ns * 1e-9:.6f} s')
        return None

    # -- which periods run ----------------------------------------------------------------
    def _threshold(self, ahead: int):
        """Stamp through which commands act in the period ``ahead`` after the next one."""
        k = len(self._starts) - 1 - self.lead + ahead
        if k >= len(self._starts):
            return _UNPUBLISHED
        return self._starts[k] if k >= 0 else _BEFORE

    def _awaits(self, threshold) -> bool:
        if threshold is _UNPUBLISHED:
            return self.engaged
        return threshold != _BEFORE and self.engaged and threshold > self._await_from

    @property
    def awaited_ns(self) -> int | None:
        """The stamp whose command the next period waits for, or None."""
        thr = self._threshold(0)
        if thr is _UNPUBLISHED or not self._awaits(thr) or self.last_stamp_ns >= thr:
            return None
        return thr

    def plan(self, periods: int, wall: float) -> list[float]:
        """Return the mean applied torques [N m] of the next periods (at most ``periods``).

        Those that may run now, in order: up to the first that waits for its command. Their
        commands are used (the caller runs them); a wait starts at ``wall`` [s].
        """
        out = []
        for ahead in range(periods):
            thr = self._threshold(ahead)
            if self._awaits(thr) and (thr is _UNPUBLISHED or self.last_stamp_ns < thr):
                if not out and self._hold_since is None:
                    self._hold_since = wall
                break
            self._use_through(math.inf if thr is _UNPUBLISHED else thr)
            out.append(self.line.step(self.command))
            self._hold_since, self._missed_now = None, False
        if out:
            self.applied = out[-1]
        return out

    def _use_through(self, threshold) -> None:
        """Put in force the latest command stamped at or before ``threshold``."""
        exact = False
        while self._commands and self._commands[0][0] <= threshold:
            stamp, self.command = self._commands.popleft()
            exact = stamp == threshold
        if not exact and self._awaits(threshold) and not self._missed_now:
            self.missed += 1                # a later command came first: this one never will

    def ran(self, period_ends_ns, wall: float) -> None:
        """Note that periods ran: their last samples (stamps [ns]) went out at wall ``wall``."""
        ends = list(period_ends_ns)
        if ends:
            self._starts.extend(ends)
            self._sent.append((ends[0], ends[-1], wall))
        if len(self._starts) >= self.lead + 2:     # the threshold of the last period run
            self._through_ns = max(self._through_ns, self._starts[-2 - self.lead])

    @property
    def waits_for_commands(self) -> bool:
        """True while periods may have to wait for commands (lockstep, or a controller on)."""
        return self.engaged

    def check_timeout(self, wall: float) -> str | None:
        """Return a missed-command message once per wait past the timeout, or None.

        Free running then goes on without the controller until it answers again.
        """
        if (self._hold_since is None or self._missed_now or self.awaited_ns is None
                or wall - self._hold_since < self.timeout_s):
            return None
        self._missed_now = True
        self.missed += 1
        text = (f'no torque command stamped {self.awaited_ns * 1e-9:.6f} s within '
                f'command_timeout_s={self.timeout_s:g} s: ')
        if self.lockstep:
            return text + 'holding the simulation'
        self.engaged, self.silent, self._hold_since = False, True, None
        text += ('going on with the last command held, without waiting, until the '
                 'controller answers again')
        self._note_event(text, wall)
        return text

    # -- running the simulator ------------------------------------------------------------
    def advance(self, sim: Simulator, torques: list[float], v0: float, v1: float):
        """Run the periods of ``torques`` (:meth:`plan`); the speed ramps v0 -> v1 [m/s].

        Runs of equal torque go in one Simulator call. Return (trajectory, torque applied at
        each sample [N m]).
        """
        m, count = self.samples_per_period, len(torques)
        parts, k = [], 0
        while k < count:
            j = k
            while j < count and torques[j] == torques[k]:
                j += 1
            sim.torque = torques[k]
            parts.append(sim.advance((j - k) * m, v0 + (v1 - v0) * k / count,
                                     v0 + (v1 - v0) * j / count))
            if len(parts[-1]) < (j - k) * m:
                break
            k = j
        return Trajectory.concatenate(parts), np.repeat(torques, m)

    # -- reporting -------------------------------------------------------------------------
    def _note_event(self, text: str, wall: float) -> None:
        self._event, self._event_wall = text, wall

    @property
    def overdue(self) -> bool:
        """True while lockstep holds past the timeout (its command is missed)."""
        return self.lockstep and self._missed_now and self.awaited_ns is not None

    def warning(self, recent_ignored: bool, wall: float) -> str | None:
        """Return the loop's WARN text for /diagnostics, or None."""
        if self.overdue:
            return f'lockstep holding: {self.missed} missed command(s)'
        if wall - self._event_wall < WARN_FOR_S:
            return (f'swivel loop: {self.missed} missed, {self.late} late command(s); last: '
                    f'{self._event}')
        if recent_ignored:
            return f'ignored swivel torque command: {self.last_reason}'
        return None

    def controller_state(self) -> str:
        """Say whether a controller is on the loop (free running) or awaited (lockstep)."""
        if self.lockstep:
            return 'lockstep'
        if self.engaged:
            return 'on the loop'
        return 'silent (missed a command)' if self.silent else 'none'

    def diagnostics(self) -> dict[str, str]:
        """Return the loop's /diagnostics values (the measurements since the last call)."""
        count, mean, worst = _stats(self.latency_s)
        _, d_mean, d_max = _stats([d * 1e-9 for d in self.delay_ns])
        held, self.latency_s, self.delay_ns, self.held_s = self.held_s, [], [], 0.0
        a = self.actuator
        return {
            'loop_mode': self.mode,
            'control_rate_hz': f'{1.0 / self.period_s:g}',
            'controller': self.controller_state(),
            'loop_delay_s': f'{self.loop_delay_s:g}',
            'applied_torque_nm': f'{self.applied:.6g}',
            'commands_accepted': str(self.accepted),
            'commands_ignored': str(sum(self.ignored.values())),
            'commands_ignored_by_reason': ', '.join(
                f'{k} {n}' for k, n in sorted(self.ignored.items())),
            'commands_missed': str(self.missed),
            'commands_late': str(self.late),
            'awaited_stamp_s': ('' if self.awaited_ns is None
                                else f'{self.awaited_ns * 1e-9:.6f}'),
            'loop_held_s': f'{held:.6f}',
            'loop_delay_measured_mean_s': f'{d_mean:.6f}',
            'loop_delay_measured_max_s': f'{d_max:.6f}',
            'loop_latency_count': str(count),
            'loop_latency_mean_s': f'{mean:.6f}',
            'loop_latency_max_s': f'{worst:.6f}',
            'actuator': (f'limit {a.torque_limit_nm:g} N m, bandwidth {a.bandwidth_hz:g} Hz, '
                         f'delay {a.delay_s:g} s'),
        }

    # -- latency --------------------------------------------------------------------------
    def _note_latency(self, stamp_ns: int, wall: float) -> None:
        for first, last, w in reversed(self._sent):
            if first <= stamp_ns <= last:
                self.latency_s.append(wall - w)
                return
            if last < stamp_ns:
                return


def _stats(values: list[float]) -> tuple[int, float, float]:
    """(count, mean, max) of ``values``; nan for none."""
    if not values:
        return 0, math.nan, math.nan
    return len(values), sum(values) / len(values), max(values)
