"""``ros2 run caster_bench recorder_node``: node ``/mcap_recorder``, records topics to a bag.

Writes a rosbag2 bag directory (``<output_dir>/<bag_name>/<bag_name>_N.mcap`` +
``metadata.yaml``, see :mod:`caster_bench.bag.writer`). By default every topic of the graph
is recorded, also topics that appear later: a timer polls the graph every
``discovery_period`` and subscribes to each new topic once it has a publisher, with the
publishers' reliability and durability (reliable / transient-local only if every
publisher offers it, as rosbag2 does), keep-last ``queue_depth``.

Hot path. The subscriptions are raw (CDR bytes, no deserialization) and are *not* served
by an rclpy executor: one dedicated thread waits on them with an rcl wait set and, for
each ready subscription, takes every queued message (``take_message`` gives the bytes and
the message info) and appends it to the open MCAP chunk. Measured on a 2-core machine:
about 25 % of a core for 10 kHz of Imu (some 20 µs of CPU per message, middleware
included), where a raw subscription spun by an executor topped out at 3 to 5 kHz. The
node's own timers and parameter services run in a ``SingleThreadedExecutor`` in the main
thread. (rclpy 7.1.6 has no public way to add a subscription to a wait set of one's own,
so the recording subscriptions are ``rclpy_implementation.Subscription`` objects created
on the node's handle, like ``Node.create_subscription`` does, without registering them
with the executor.)

Times: MCAP log time = ``received_timestamp`` of the message info (the middleware's
receive time, system clock, ns); publish time = ``source_timestamp`` (the sender's publish
time); MCAP sequence = the publisher's ``publication_sequence_number``.

Losses are counted, never silent, by :mod:`caster_bench.sample_loss` (the bench's one
count): per topic from the publication sequence numbers -- what each publisher sent
before the recorder subscribed, the gaps, a publisher that restarts -- and for every
``sensor_msgs/msg/Imu`` topic also the samples after the last one received, up to the
simulator's last ``/clock`` (when ``/clock`` is recorded; otherwise the end is said to be
unknown). The totals are computed once per flush and go to the log, to ``/diagnostics``
(status ``mcap_recorder``) and to ``custom_data`` of ``metadata.yaml``.

Durability: the open chunk is closed and handed to the OS every ``flush_period`` (and
whenever it reaches ``chunk_size``), ``metadata.yaml`` is rewritten every
``checkpoint_period``; a SIGKILL loses at most the last ``flush_period`` of data.
SIGINT / SIGTERM finish the bag (summary, final ``metadata.yaml``) and exit 0.
Timers (graph poll, diagnostics) run on the steady clock, whatever ``use_sim_time`` says:
topics are found and reported at once, also before any ``/clock`` and after the
simulator stopped.
Exit status 2: bad parameter (one line naming the value and the limit) or output path
(existing bag, unwritable directory); 1: a write failed while recording (the bag keeps
what was flushed before).
"""

from __future__ import annotations

import importlib
import json
import os
import signal
import struct
import sys
import threading
import time

from caster_bench import sample_loss

IMU_TYPE = "sensor_msgs/msg/Imu"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
CLOCK_TOPIC = "/clock"
NODE_NAME = "mcap_recorder"
END_WAIT_S = 0.5       # at the stop, wall s to wait for the /clock of the last samples


class ConfigError(ValueError):
    pass


def default_bag_name() -> str:
    """Like rosbag2: ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")


class _Sub:
    """One recorded topic (owned by the recording thread)."""

    __slots__ = ("name", "type", "msg_class", "handle", "topic_id", "count", "qos",
                 "publishers", "max_publishers", "counter", "seqs", "stamps")

    def __init__(self, name, type_name, msg_class, topic_id, qos):
        self.name = name
        self.type = type_name
        self.msg_class = msg_class
        self.handle = None
        self.topic_id = topic_id
        self.count = 0
        self.publishers: tuple = ()  # endpoint GIDs at the last graph poll
        self.max_publishers = 0
        self.counter = sample_loss.SequenceCounter()
        self.seqs: list[int] = []    # since the last count (hot path appends)
        # header stamps [ns] (Imu: samples; Clock: the simulator's time), else None
        self.stamps: list[int] | None = [] if type_name in (IMU_TYPE, CLOCK_TYPE) else None
        self.qos = qos


def import_message(type_name: str):
    from caster_bench.bag.schema import split_type
    from rclpy.type_support import check_for_type_support
    pkg, ns, name = split_type(type_name)
    cls = getattr(importlib.import_module(f"{pkg}.{ns}"), name)
    check_for_type_support(cls)
    return cls


def main(argv=None):  # noqa: C901 - one place for the node's life cycle
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from caster_sim.ros.spin import init

    args = sys.argv if argv is None else argv
    if not init(NODE_NAME, args, signal_handler_options=SignalHandlerOptions.NO):
        return 2
    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    from rclpy.exceptions import (InvalidParameterTypeException,
                                  InvalidParameterValueException)
    try:
        node = RecorderNode()
    except (ConfigError, InvalidParameterValueException, InvalidParameterTypeException,
            ValueError) as exc:
        print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = 0
    try:
        while not stop.is_set() and not node.failed.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        status = node.finish()
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


def _lazy_node_class():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rcl_interfaces.msg import ParameterDescriptor, ParameterType
    from rclpy.clock import Clock, ClockType
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                           ReliabilityPolicy)

    from caster_sim.ros.contract import IMU_QOS
    from caster_sim.ros.sim_watch import SimulatorWatch
    from caster_sim.ros.ros_params import (Decl, ValidatedParameters, bool_descriptor,
                                           finite_check, float_descriptor, int_descriptor)

    from caster_bench.bag import metadata as md
    from caster_bench.bag.schema import MessageDefinitions, SchemaError
    from caster_bench.bag.writer import BagError, BagWriter

    class _RecorderNode(Node):
        def __init__(self):
            super().__init__(NODE_NAME)
            self.failed = threading.Event()
            self._declare()
            self._defs = MessageDefinitions()
            bag_dir = os.path.join(self._output_dir, self._bag_name)
            self._subs: list[_Sub] = []
            self._known: dict[str, _Sub | None] = {}     # None: skipped (reason logged)
            self._pending: list[tuple] = []
            self._pending_lock = threading.Lock()
            self._write_error: str | None = None
            self._started = time.time()
            self._last_clock: int | None = None   # ns, the last /clock recorded
            self._losses = self._totals()
            try:
                self.writer = BagWriter(
                    bag_dir, chunk_size=self._chunk_size, compression=self._compression,
                    max_duration_ns=int(self._max_duration * 1e9), max_size=self._max_size,
                    definitions=self._defs, custom_data=self._custom_data)
            except (BagError, OSError) as exc:
                self.destroy_node()
                raise ConfigError(str(exc)) from None
            self.bag_dir = self.writer.bag_dir
            self._wake = _rclpy.GuardCondition(self.context.handle)
            self._stop = False
            self._thread = threading.Thread(target=self._record_loop, name="mcap_recorder",
                                            daemon=True)
            self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self._thread.start()
            self._discover()
            # steady: the graph poll and the status must not wait for (or stop with) /clock
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(self._discovery_period, self._discover, clock=steady)
            self.create_timer(self._diag_period, self._publish_diagnostics, clock=steady)
            # as every bench node: a simulator that falls silent is reported at once
            self._sim_watch = SimulatorWatch(
                self, on_alive=lambda alive: self._publish_diagnostics())
            self.get_logger().info(
                f"recording to {self.bag_dir} ("
                + ("all topics" if not self._topics else ", ".join(sorted(self._topics)))
                + ")")
            print(f"{NODE_NAME}: recording to {self.bag_dir}", flush=True)

        # -- parameters ------------------------------------------------------------------
        def _declare(self):
            def fd(desc, unit, low, high, low_open=False):
                return float_descriptor(desc, unit, low, high, low_open=low_open,
                                        read_only=True)

            def idesc(desc, unit, low, high):
                return int_descriptor(desc, unit, low, high, read_only=True)

            def sdesc(desc, array=False):
                return ParameterDescriptor(
                    type=(ParameterType.PARAMETER_STRING_ARRAY if array
                          else ParameterType.PARAMETER_STRING), description=desc,
                    read_only=True)

            # no default value can say "empty string array": declared by type, unchecked
            topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, sdesc(
                "topics to record (fully qualified); empty: every topic, also those that "
                "appear later", array=True)).value
            decls = [
                Decl("output_dir", ".", sdesc("directory in which the bag directory is "
                                              "created (must exist and be writable)")),
                Decl("bag_name", "", sdesc("name of the bag directory (never overwritten); "
                                           "empty: rosbag2_YYYY_MM_DD-HH_MM_SS")),
                Decl("max_bag_duration", 0.0, fd(
                    "split into <bag>_N.mcap files of this much recorded time (0: no split)",
                    "s", 0.0, 1e9), check=finite_check(0.0, 1e9, unit="s")),
                Decl("max_bag_size", 0, idesc("split into files of about this size (0: no "
                                              "split; at least 65536 otherwise)", "bytes",
                                              0, 2**62)),
                Decl("chunk_size", 64 * 1024, idesc("MCAP chunk size", "bytes", 1024, 2**30)),
                Decl("compression", "zstd", sdesc("chunk compression: zstd, lz4, none")),
                Decl("flush_period", 0.5, fd(
                    "the open chunk is handed to the OS at least this often (what a SIGKILL "
                    "can lose)", "s", 0.01, 60.0), check=finite_check(0.01, 60.0, unit="s")),
                Decl("checkpoint_period", 2.0, fd(
                    "metadata.yaml is rewritten this often", "s", 0.1, 3600.0),
                    check=finite_check(0.1, 3600.0, unit="s")),
                Decl("discovery_period", 0.2, fd(
                    "how often the graph is polled for new topics (steady clock)", "s",
                    0.01, 60.0), check=finite_check(0.01, 60.0, unit="s")),
                Decl("diagnostics_period", 1.0, fd(
                    "period of the mcap_recorder status on /diagnostics (steady clock)",
                    "s", 0.05, 3600.0), check=finite_check(0.05, 3600.0, unit="s")),
                # the simulator's whole kept Imu history: a reader depth below it drops
                # the oldest of the history a late recorder gets at once
                Decl("queue_depth", IMU_QOS.depth, idesc(
                    "keep-last depth of every recording subscription (absorbs bursts; the "
                    "default holds the simulator's whole transient-local Imu history)",
                    "messages", 1, 1000000)),
                Decl("include_hidden_topics", False, bool_descriptor(
                    "also record topics whose name has a part starting with '_'",
                    read_only=True)),
            ]
            v = ValidatedParameters(self, decls).values
            self._topics = {t if t.startswith("/") else "/" + t for t in (topics or []) if t}
            self._output_dir = v["output_dir"]
            self._bag_name = v["bag_name"] or default_bag_name()
            self._max_duration = v["max_bag_duration"]
            self._max_size = v["max_bag_size"]
            self._chunk_size = v["chunk_size"]
            self._compression = v["compression"]
            self._flush_period = v["flush_period"]
            self._checkpoint_period = v["checkpoint_period"]
            self._discovery_period = v["discovery_period"]
            self._diag_period = v["diagnostics_period"]
            self._queue_depth = v["queue_depth"]
            self._hidden = v["include_hidden_topics"]
            checks = [
                (self._compression in ("zstd", "lz4", "none"),
                 f"compression={self._compression!r} must be one of zstd, lz4, none"),
                (self._max_size == 0 or self._max_size >= 65536,
                 f"max_bag_size={self._max_size} bytes must be 0 or >= 65536"),
                ("/" not in self._bag_name and self._bag_name not in (".", ".."),
                 f"bag_name={self._bag_name!r} must be a plain directory name"),
            ]
            for ok, why in checks:
                if not ok:
                    raise ConfigError(why)
            out = os.path.abspath(os.path.expanduser(self._output_dir))
            if not os.path.isdir(out):
                raise ConfigError(f"output_dir={self._output_dir!r} does not exist or is not "
                                  "a directory")
            if not os.access(out, os.W_OK | os.X_OK):
                raise ConfigError(f"output_dir={self._output_dir!r} is not writable")
            self._output_dir = out

        # -- discovery (executor thread) -------------------------------------------------
        def _wanted(self, name: str) -> bool:
            if self._topics:
                return name in self._topics
            if not self._hidden and any(part.startswith("_") for part in name.split("/")):
                return False
            return True

        def _discover(self):
            if self.failed.is_set():
                return
            try:
                self._discover_once()
            except Exception as exc:  # noqa: BLE001 - a graph query failed: try again later
                self.get_logger().warn(f"graph poll failed: {type(exc).__name__}: {exc}")

        def _discover_once(self):
            new = []
            for name, types in self.get_topic_names_and_types():
                if name in self._known:
                    sub = self._known[name]
                    if sub is not None:
                        self._update_publishers(sub)
                    continue
                if not self._wanted(name):
                    continue
                if len(types) != 1:
                    self.get_logger().warn(f"{name}: not recorded, it has several types "
                                           f"{types}")
                    self._known[name] = None
                    continue
                infos = self.get_publishers_info_by_topic(name)
                if not infos:
                    continue   # no publisher yet: no QoS to adapt to
                type_name = types[0]
                try:
                    cls = import_message(type_name)
                    schema_text = self._defs.full_text(type_name)
                except (ImportError, AttributeError, SchemaError) as exc:
                    self.get_logger().error(f"{name}: not recorded, type {type_name} is not "
                                            f"available here: {exc}")
                    self._known[name] = None
                    continue
                offered = []
                for info in infos:
                    q = md.qos_to_dict(info.qos_profile)
                    if q not in offered:
                        offered.append(q)
                reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                               for i in infos)
                latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                              for i in infos)
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self._queue_depth,
                                 reliability=(ReliabilityPolicy.RELIABLE if reliable
                                              else ReliabilityPolicy.BEST_EFFORT),
                                 durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                             else DurabilityPolicy.VOLATILE))
                type_hash = infos[0].topic_type_hash
                type_hash = str(type_hash) if type_hash is not None else ""
                if not type_hash.startswith("RIHS01_"):
                    type_hash = self._defs.type_hash(type_name)
                sub = _Sub(name, type_name, cls, -1, qos)
                sub.publishers = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
                sub.max_publishers = len(infos)
                self._known[name] = sub
                new.append((sub, offered, type_hash, schema_text))
            if new:
                with self._pending_lock:
                    self._pending.extend(new)
                self._wake.trigger_guard_condition()

        def _update_publishers(self, sub: _Sub):
            """A new set of publishers: their QoS goes into metadata.yaml."""
            infos = self.get_publishers_info_by_topic(sub.name)
            gids = tuple(sorted(bytes(i.endpoint_gid) for i in infos))
            if gids != sub.publishers:
                new = [md.qos_to_dict(i.qos_profile) for i in infos]
                with self._pending_lock:
                    self._pending.append((sub, new, None, None))
            sub.publishers = gids
            sub.max_publishers = max(sub.max_publishers, len(gids))

        # -- recording thread ------------------------------------------------------------
        def _apply_pending(self):
            with self._pending_lock:
                pending, self._pending = self._pending, []
            changed = False
            for sub, offered, type_hash, schema_text in pending:
                if schema_text is None:           # more publishers on a recorded topic
                    if sub.topic_id >= 0:
                        self.writer.add_qos(sub.topic_id, offered)
                    continue
                sub.topic_id = self.writer.add_topic(sub.name, sub.type, offered, type_hash,
                                                     schema_text)
                with self.handle:
                    sub.handle = _rclpy.Subscription(self.handle, sub.msg_class, sub.name,
                                                     sub.qos.get_c_qos_profile())
                self._subs.append(sub)
                changed = True
                reliable = sub.qos.reliability == ReliabilityPolicy.RELIABLE
                latched = sub.qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
                self.get_logger().info(
                    f"recording {sub.name} [{sub.type}] "
                    f"({'reliable' if reliable else 'best effort'}, "
                    f"{'transient local' if latched else 'volatile'})")
            return changed

        def _drain(self, sub: _Sub, limit: int) -> int:
            """Take and write up to ``limit`` queued messages of one subscription."""
            take = sub.handle.take_message
            cls = sub.msg_class
            write = self.writer.write
            tid = sub.topic_id
            seqs = sub.seqs
            stamps = sub.stamps
            unpack = struct.unpack_from
            n = 0
            while n < limit:
                r = take(cls, True)
                if r is None:
                    break
                data, info = r
                seq = info["publication_sequence_number"] or 0
                log_time = info["received_timestamp"] or time.time_ns()
                write(tid, log_time, data, info["source_timestamp"] or log_time, seq)
                seqs.append(seq)
                if stamps is not None:   # the leading Time (sample_loss.stamp_ns), inlined
                    s, ns = unpack("<iI" if data[1] == 1 else ">iI", data, 4)
                    stamps.append(s * 1_000_000_000 + ns)
                n += 1
            sub.count += n
            return n

        def _record_loop(self):
            ws = None
            subs_by_ptr: dict[int, _Sub] = {}
            next_flush = time.monotonic() + self._flush_period
            next_checkpoint = time.monotonic() + self._checkpoint_period
            wait_ns = int(min(self._flush_period, 0.1) * 1e9)
            try:
                while not self._stop:
                    if self._pending and self._apply_pending():
                        ws = None
                    if ws is None:
                        ws = _rclpy.WaitSet(len(self._subs), 1, 0, 0, 0, 0, self.context.handle)
                        subs_by_ptr = {s.handle.pointer: s for s in self._subs}
                    ws.clear_entities()
                    for s in self._subs:
                        ws.add_subscription(s.handle)
                    ws.add_guard_condition(self._wake)
                    ws.wait(wait_ns)
                    for ptr in ws.get_ready_entities("subscription"):
                        sub = subs_by_ptr.get(ptr)
                        if sub is not None:
                            self._drain(sub, 2000)
                    now = time.monotonic()
                    if now >= next_flush:
                        next_flush = now + self._flush_period
                        self._periodic(now >= next_checkpoint)
                        if now >= next_checkpoint:
                            next_checkpoint = now + self._checkpoint_period
                # stopping: take what is still queued, then finish the bag
                if self._pending:
                    self._apply_pending()
                # The simulator publishes each chunk's samples, then its /clock: a stop
                # between the two would leave the end unknown, so wait briefly for it.
                deadline = time.monotonic() + END_WAIT_S
                while True:
                    n = sum(self._drain(s, 100000) for s in self._subs)
                    self._count_losses()
                    if not n and (self._clock_covers() or time.monotonic() > deadline):
                        break
                    if not n:
                        time.sleep(0.01)
            except BagError as exc:
                self._write_error = str(exc)
                self.get_logger().error(f"recording stopped: {exc}")
                self.failed.set()
            except Exception as exc:  # noqa: BLE001 - report, keep the bag readable
                self._write_error = f"{type(exc).__name__}: {exc}"
                self.get_logger().error(f"recording thread failed: {self._write_error}")
                self.failed.set()

        def _periodic(self, checkpoint: bool):
            self._count_losses()
            if self.writer.flush():
                self.get_logger().info(f"split: now writing {self.writer.current_file}")
            if checkpoint:
                self.writer.checkpoint()

        def _count_losses(self):
            """Feed what was taken since the last count to each topic's counter (the
            recording thread); the totals are then computed once, for every report."""
            for s in list(self._subs):
                if not s.seqs:
                    continue
                seqs, s.seqs = s.seqs, []
                stamps = None
                if s.stamps is not None:
                    stamps, s.stamps = s.stamps, []
                if s.type == CLOCK_TYPE:
                    if s.name == CLOCK_TOPIC:
                        self._last_clock = stamps[-1]
                    stamps = None      # a clock may repeat a time: not a sample stream
                new = s.counter.feed(seqs, stamps)
                if new and (s.max_publishers <= 1 or s.type == IMU_TYPE):
                    self.get_logger().warn(
                        f"{s.name}: {new} messages missing (sequence numbers: "
                        f"{s.counter.at_start} before the first of each publisher, "
                        f"{s.counter.in_gaps} in gaps so far)")
            self._losses = self._totals()

        def _clock_covers(self) -> bool:
            """True when no /clock is recorded or it has reached every Imu sample."""
            if not any(s.name == CLOCK_TOPIC for s in self._subs):
                return True
            last = [s.counter.last_stamp for s in self._subs if s.type == IMU_TYPE]
            return self._last_clock is not None and all(
                t is None or t <= self._last_clock for t in last)

        def _totals(self) -> dict:
            subs = list(self._subs)
            clock_known = any(s.name == CLOCK_TOPIC for s in subs)
            per = {}
            for s in subs:
                if s.type == IMU_TYPE:
                    per[s.name] = s.counter.report(self._last_clock, clock_known)
                else:
                    per[s.name] = s.counter.report(None, False)
            imu = {s.name: per[s.name] for s in subs if s.type == IMU_TYPE}
            # Several publishers at once: their numbers are told apart only approximately
            # (the message info carries no publisher id).
            multi = sorted(s.name for s in subs if s.max_publishers > 1)
            return {
                "per_topic": per,
                "imu": imu,
                "imu_text": "; ".join(
                    f"{n}: {loss.describe()}"
                    + (" (several publishers seen at once: approximate)" if n in multi else "")
                    for n, loss in imu.items()) or "no Imu topic recorded",
                "approximate": multi,
                # live: the samples known missing (the end settles only at the finish)
                "imu_missing": sum(loss.known for loss in imu.values()),
                "imu_so_far": sum((loss.at_start or 0) + loss.in_gaps for loss in imu.values()),
                "other_missing": sum(loss.known for n, loss in per.items()
                                     if n not in imu and n not in multi),
                "publishers": {s.name: s.max_publishers for s in subs},
            }

        # -- reporting -------------------------------------------------------------------
        def _custom_data(self) -> dict[str, str]:
            t = self._losses
            per = t["per_topic"]
            detail = {n: dict(loss.as_dict(), publishers_seen=t["publishers"].get(n, 0))
                      for n, loss in per.items()}
            data = {
                "caster_bench.recorder": NODE_NAME,
                "caster_bench.received": json.dumps({n: loss.received
                                                     for n, loss in per.items()},
                                                    sort_keys=True),
                "caster_bench.imu_loss": t["imu_text"],
                "caster_bench.imu_missing": str(t["imu_missing"]),
                "caster_bench.lost_by_sequence": str(t["imu_missing"] + t["other_missing"]),
                "caster_bench.loss": json.dumps(detail, sort_keys=True),
            }
            if self._write_error:
                data["caster_bench.error"] = self._write_error
            return data

        def _publish_diagnostics(self):
            t = self._losses
            per = t["per_topic"]
            st = DiagnosticStatus(name=NODE_NAME, hardware_id=self.get_fully_qualified_name())
            if self.failed.is_set() or self.writer.failed:
                st.level = DiagnosticStatus.ERROR
                st.message = f"not recording: {self._write_error or self.writer.error}"
            elif self._sim_watch.sim_time is not None and not self._sim_watch.alive:
                # only once a simulator was seen: the recorder also records without one
                st.level = DiagnosticStatus.ERROR
                st.message = f"{self._sim_watch.describe()}; still recording" + (
                    f", LOST: {t['imu_text']}" if t["imu_so_far"] else "")
            elif t["imu_so_far"]:
                st.level = DiagnosticStatus.WARN
                st.message = f"recording, LOST: {t['imu_text']}"
            else:
                st.level = DiagnosticStatus.OK
                st.message = "recording, no Imu sample missing so far"
            values = [("bag", self.bag_dir), ("file", self.writer.current_file),
                      ("messages", str(sum(loss.received for loss in per.values()))),
                      ("bytes", str(self.writer.bytes_written)),
                      ("imu_missing", str(t["imu_so_far"])),
                      ("other_missing", str(t["other_missing"])),
                      ("simulator_alive", "true" if self._sim_watch.alive else "false")]
            for name, loss in sorted(per.items()):
                values.append((f"received {name}", str(loss.received)))
                if loss.known:
                    values.append((f"missing {name}", str(loss.known)))
            st.values = [KeyValue(key=k, value=v) for k, v in values]
            arr = DiagnosticArray(status=[st])
            arr.header.stamp = self.get_clock().now().to_msg()
            self._diag_pub.publish(arr)

        # -- end -------------------------------------------------------------------------
        def finish(self) -> int:
            """Stop the recording thread and finish the bag; the exit status."""
            self._stop = True
            try:
                self._wake.trigger_guard_condition()
            except Exception:  # noqa: BLE001
                pass
            self._thread.join(timeout=30.0)
            self._losses = self._totals()
            log = self.get_logger()
            if self.writer.failed:
                log.error(f"bag {self.bag_dir} is incomplete: {self.writer.error}")
                print(f"{NODE_NAME}: error: {self.writer.error}", file=sys.stderr, flush=True)
                return 1
            try:
                self.writer.close()
            except BagError as exc:
                log.error(f"could not finish the bag {self.bag_dir}: {exc}")
                print(f"{NODE_NAME}: error: {exc}", file=sys.stderr, flush=True)
                return 1
            if self._write_error:
                print(f"{NODE_NAME}: error: {self._write_error}", file=sys.stderr, flush=True)
                return 1
            t = self._losses
            total = sum(loss.received for loss in t["per_topic"].values())
            msg = (f"bag finished: {self.bag_dir}, {total} messages on "
                   f"{len(t['per_topic'])} topics; Imu: {t['imu_text']}; other topics: "
                   f"{t['other_missing']} messages missing (published before the recorder "
                   "subscribed, or lost)" + (
                       "; not counted exactly with several publishers at once: "
                       + ", ".join(n for n in t["approximate"] if n not in t["imu"])
                       if set(t["approximate"]) - set(t["imu"]) else ""))
            imu_complete = all(loss.total == 0 for loss in t["imu"].values())
            (log.info if imu_complete else log.warn)(msg)
            for s in self._subs:
                if s.handle is not None:
                    s.handle.destroy_when_not_in_use()
            return 0

    return _RecorderNode


def RecorderNode():  # noqa: N802 - a factory that looks like the class
    global _NODE_CLASS
    if _NODE_CLASS is None:
        _NODE_CLASS = _lazy_node_class()
    return _NODE_CLASS()


_NODE_CLASS = None


if __name__ == "__main__":
    sys.exit(main())
