"""An independent reading of a bench bag: its simulator runs, their losses, a hit's window.

Written for the tests, apart from the product's reader and rules: the MCAP records are
read with the ``mcap`` library (the publication sequence numbers and times), the
messages deserialized with ``rosbags``. A sample continues the writer whose last number
is the closest below its own and whose last stamp is below its own (after a second of
silence: its very next number only); anything else is a new writer (a restarted
simulator, or a second one). Each writer's lost samples: its
first number - 1, the jumps of its numbers, and, when the recording ended cleanly, the
samples stamped after its last one up to its simulator's last /clock.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
IMU, CLOCK, ACK = '/caster/imu', '/clock', '/caster_sim/hit_ack'


@dataclass
class Writer:
    """One Imu writer of the bag."""

    first_seq: int
    seq: list = field(default_factory=list)
    stamp: list = field(default_factory=list)     # ns
    pub: list = field(default_factory=list)       # ns
    clock: int | None = None                      # its simulator's last /clock [ns]

    @property
    def at_start(self) -> int:
        return self.first_seq - 1

    @property
    def in_gaps(self) -> int:
        return self.seq[-1] - self.seq[0] + 1 - len(self.seq)

    def at_end(self) -> int | None:
        """Count the samples after its last one up to its /clock (None: no clock for it)."""
        if self.clock is None or self.clock < self.stamp[-1]:
            return None
        step = self.stamp[-1] - self.stamp[-2] if len(self.stamp) > 1 else None
        return 0 if self.clock == self.stamp[-1] else round(
            (self.clock - self.stamp[-1]) / step)

    def window_missing(self, t_hit_ns: int, t_end_ns: int) -> int:
        """Count those missing by number from the last one at or before the hit to t_end."""
        i0 = max([i for i, s in enumerate(self.stamp) if s <= t_hit_ns], default=0)
        i1 = max(i for i, s in enumerate(self.stamp) if s <= t_end_ns)
        return self.seq[i1] - self.seq[i0] + 1 - (i1 - i0 + 1)


def _continue(writers: list[Writer], seq: int, stamp: int, pub: int) -> Writer | None:
    best = None
    for w in writers:
        # after a second of silence only its very next number goes on (a new writer
        # would have missed messages)
        near = seq == w.seq[-1] + 1 or pub - w.pub[-1] <= 10**9
        # of two alike (a restarted simulator repeats the numbers and stamps of the one
        # before), the one that published last
        if seq > w.seq[-1] and stamp > w.stamp[-1] and near and (
                best is None or (w.seq[-1], w.pub[-1]) > (best.seq[-1], best.pub[-1])):
            best = w
    return best


def read(bag_dir) -> tuple[list[Writer], list[tuple[float, float, int]]]:
    """Return the bag's Imu writers (in the order they began) and its applied hits.

    The hits as (hit id, t_applied s, publication ns of the acknowledgement).
    """
    writers: list[Writer] = []
    clocks: list[tuple[int, int, int]] = []
    acks: list[tuple[float, float, int]] = []
    imu = []
    for path in sorted(Path(bag_dir).glob('*.mcap')):
        with open(path, 'rb') as f:
            for schema, channel, msg in make_reader(f).iter_messages(topics=[IMU, CLOCK, ACK]):
                m = TS.deserialize_cdr(msg.data, schema.name)
                if channel.topic == ACK:
                    d = list(m.data)
                    if len(d) == 6 and d[1] in (0.0, 1.0):       # applied, on time or late
                        acks.append((d[0], d[2], msg.publish_time))
                elif channel.topic == CLOCK:
                    clocks.append((msg.sequence, m.clock.sec * 10**9 + m.clock.nanosec,
                                   msg.publish_time))
                else:
                    imu.append((msg.sequence, m.header.stamp.sec * 10**9
                                + m.header.stamp.nanosec, msg.publish_time))
    # in the order they were published (each writer's own order)
    imu.sort(key=lambda x: x[2])
    clocks.sort(key=lambda x: x[2])
    for seq, stamp, pub in imu:
        w = _continue(writers, seq, stamp, pub)
        if w is None:
            if any(x.seq[-1] == seq and x.stamp[-1] == stamp and x.pub[-1] == pub
                   for x in writers):
                continue                 # the same sample again
            w = Writer(seq)
            writers.append(w)
        w.seq.append(seq)
        w.stamp.append(stamp)
        w.pub.append(pub)
    # each writer's simulator's /clock: the clock writer publishing alongside it
    clock_writers: list[list[tuple[int, int, int]]] = []
    for c in clocks:
        cw = max((x for x in clock_writers if c[0] > x[-1][0] and c[1] >= x[-1][1]
                  and (c[0] == x[-1][0] + 1 or c[2] - x[-1][2] <= 10**9)),
                 key=lambda x: (x[-1][0], x[-1][2]), default=None)   # alike: the later
        if cw is None:
            clock_writers.append([c])
        else:
            cw.append(c)
    # its simulator's clock: the one publishing alongside it whose time was nearest its
    # own when it last published (two simulators at once run at other times)
    for w in writers:
        alongside = [x for x in clock_writers
                     if x[0][2] <= w.pub[-1] + 10**9 and x[-1][2] >= w.pub[0] - 10**9]

        def distance(x):
            before = [c for c in x if c[2] <= w.pub[-1]] or x[:1]
            return abs(before[-1][1] - w.stamp[-1])
        if alongside:
            w.clock = min(alongside, key=distance)[-1][1]
    return writers, acks


def writer_of(writers: list[Writer], sent_ns: int) -> Writer | None:
    """Return the writer that was publishing when an ack was sent (None: none)."""
    live = [w for w in writers if w.pub[0] - 10**9 <= sent_ns <= w.pub[-1] + 10**9]
    return min(live, key=lambda w: abs(w.pub[-1] - sent_ns) if sent_ns > w.pub[-1] else 0,
               default=None)


def losses(writers: list[Writer], end_clean: bool) -> list[dict]:
    """Per writer: received, start, gaps, end (None: unknown), total (None: unknown).

    A writer that a later one outlived by a second ended before the recording did: its
    end is proven by its /clock; the last ones' only when the recording ended cleanly.
    """
    out = []
    for i, w in enumerate(writers):
        ended = any(x.pub[-1] - w.pub[-1] >= 10**9 for x in writers[i + 1:])
        end = w.at_end() if (ended or end_clean) else None
        total = None if end is None else w.at_start + w.in_gaps + end
        out.append({'received': len(w.seq), 'at_start': w.at_start, 'in_gaps': w.in_gaps,
                    'at_end': end, 'lost': total,
                    'lost_at_least': w.at_start + w.in_gaps + (end or 0)})
    return out
