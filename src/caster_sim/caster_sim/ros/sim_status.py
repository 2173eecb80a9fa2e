"""The status of ``/caster_sim`` on ``/diagnostics``: its counters, events and level.

ERROR while the integration has diverged; WARN while the simulator falls behind its pacing
by more than ``LAG_WARN_S``, while a lockstep period waits past its timeout, for
``WARN_FOR_S`` after a torque command came late, was missed or was ignored, or after a late
or rejected hit; OK otherwise (saying so when a controller on the swivel loop holds the pace
below the requested real-time factor). The values are the node's (sim time, speed, pacing,
the real-time factor reached, counts) and the swivel loop's (caster_sim.ros.swivel_loop).
"""

from __future__ import annotations

import math
import time
from typing import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from caster_sim.ros.contract import ACK_APPLIED_LATE

LAG_WARN_S = 0.1       # wall-clock lag behind the pacing that counts as falling behind
PACE_WINDOW_S = 1.0    # wall time over which the real-time factor reached is measured
WARN_FOR_S = 5.0       # wall time the status stays WARN after a late hit or a bad command


class SimStatus:
    """Counters and events of the sim node, and its /diagnostics status (module doc)."""

    def __init__(self, name: str, logger):
        self.name, self._log = name, logger
        self.counts = {'hits': 0, 'late_hits': 0, 'rejected_hits': 0}
        self.lag_s = self.max_lag_s = 0.0
        self.behind = False
        self.last_event = ''
        self._event_wall = self._command_wall = -math.inf
        self._pace: tuple[float, float] | None = None
        self.rtf_reached = math.nan
        self.rtf = math.nan

    def event(self, text: str, warn: bool = True) -> None:
        """``text`` is the last event; a warning one keeps the status WARN for a while."""
        self.last_event = text
        if warn:
            self._event_wall = time.monotonic()

    def hit(self, ack) -> bool:
        """Count and log a hit's answer (contract.HitAck).

        Return True for a late or rejected hit (a warning, WARN for a while).
        """
        self.counts['hits' if ack.applied else 'rejected_hits'] += 1
        if ack.applied and ack.status != ACK_APPLIED_LATE:
            self._log.info(f'hit {ack.hit_id:.0f} scheduled: {ack.peak:g} N half-sine, '
                           f'{ack.duration * 1e3:g} ms at t={ack.t_applied:.6f} s')
            return False
        self.counts['late_hits'] += ack.applied
        self.event(ack.reason)
        self._log.warning(ack.reason)
        return True

    def command_ignored(self) -> None:
        """Note that a torque command was ignored (WARN for a while)."""
        self._command_wall = time.monotonic()

    def pace(self, t_sim: float, rtf: float) -> None:
        """Note simulated time ``t_sim`` [s] now, at ``rtf`` requested.

        The real-time factor reached is measured over the last PACE_WINDOW_S of wall time or
        more.
        """
        wall, self.rtf = time.monotonic(), float(rtf)
        if self._pace is None:
            self._pace = (wall, t_sim)
        elif wall - self._pace[0] >= PACE_WINDOW_S:
            self.rtf_reached = (t_sim - self._pace[1]) / (wall - self._pace[0])
            self._pace = (wall, t_sim)

    def lag(self, lag_s: float, rtf: float) -> bool:
        """Record the lag [s] behind the pacing at ``rtf``.

        Return True (and a warning when it starts) when falling behind starts or ends.
        """
        self.lag_s = lag_s
        self.max_lag_s = max(self.max_lag_s, lag_s)
        if (lag_s > LAG_WARN_S) == self.behind:
            return False
        self.behind = not self.behind
        if self.behind:
            self._log.warning(f'falling behind real_time_factor {rtf:g}: {lag_s:.3f} s of '
                              'wall time late; catching up (no sample is skipped)')
        return True

    def array(self, failure: str | None, loop, values: Mapping[str, str], stamp):
        """Return the DiagnosticArray (stamp ``stamp``) of the node's ``values`` and the loop's.

        The lag maximum restarts.
        """
        wall = time.monotonic()
        loop_warning = loop.warning(wall - self._command_wall < WARN_FOR_S, wall)
        st = DiagnosticStatus(name=self.name, hardware_id=self.name)
        if failure is not None:
            st.level, st.message = DiagnosticStatus.ERROR, f'diverged: {failure}'
        elif self.behind:
            st.level = DiagnosticStatus.WARN
            st.message = f'falling behind real time: lag {self.lag_s:.3f} s'
        elif loop_warning is not None:
            st.level, st.message = DiagnosticStatus.WARN, loop_warning
        elif wall - self._event_wall < WARN_FOR_S:
            st.level, st.message = DiagnosticStatus.WARN, self.last_event
        elif loop.waits_for_commands and self.rtf_reached < 0.9 * self.rtf:
            st.level = DiagnosticStatus.OK
            st.message = (f'running at real-time factor {self.rtf_reached:.2f} of '
                          f'{self.rtf:g}: paced by the controller on the swivel loop')
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running'
        merged = {
            'state': 'diverged' if failure is not None else 'running', **values,
            'real_time_factor_reached': f'{self.rtf_reached:.4g}',
            'lag_s': f'{self.lag_s:.6f}', 'max_lag_s': f'{self.max_lag_s:.6f}',
            **{k: str(n) for k, n in self.counts.items()},
            'last_event': self.last_event, 'reason': failure or '', **loop.diagnostics()}
        st.values = [KeyValue(key=k, value=v) for k, v in merged.items()]
        self.max_lag_s = self.lag_s
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = stamp
        return arr
