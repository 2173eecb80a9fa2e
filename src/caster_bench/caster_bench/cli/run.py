"""`caster-bench run`: start the whole bench, run a scenario, stop everything cleanly.

The nodes of the bench (caster_bench.bench.definition.BENCH_NODES: the recorder, the
simulator, the treadmill, the pendulum and the detector; with --damper the swivel damper
too) start as separate processes, resolved from the ament index as `ros2 run` does, each with
--params-file defaults.yaml and the case file from share/caster_sim/config (and the files of
--params-file; which files applied is printed). The simulator publishes /clock at the
real-time factor; every other node runs on that simulated time. Once every node answers and
hears the others (the scenario's time zero), the speed is set on /treadmill (a parameter
call), the pendulum fires at the given simulated times after that, and each verdict of
/shimmy_detector is printed.
At the end of --duration (simulated seconds after time zero), on Ctrl-C (SIGINT) or
SIGTERM, all nodes are stopped (SIGTERM, SIGKILL after a timeout) and the exit
code is 0; it is 1 if a node died or the bench did not come up, 2 if a node refused its
parameters at its start (a parameter file given with --params-file is checked before
anything starts: a wrong type or a name no node declares is one line, exit 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import signal
import sys
import threading
import time

from caster_sim.physics.params import ParameterError, ParamSpec, SPEED_MAX_MPS, value_text

from ._common import (actuator_value, add_case, argument_type, input_file, number,
                      output_dir, refuse_existing, refuse_unused)

_DURATION = ParamSpec('s', 'scenario duration (simulated)', 0.0, 1.0e6, low_open=True)
_FIRE_AT = ParamSpec('s', 'simulated time of a fire', 0.0, 1.0e6)
_SPEED = ParamSpec('m/s', 'roller speed set point', 0.0, SPEED_MAX_MPS)
_READY_TIMEOUT = ParamSpec('s', 'ready timeout', 0.0, 3600.0, low_open=True)


@argument_type
def params_file(text: str):
    """Check a --params-file (argparse type): a regular file of bounded YAML, a mapping.

    What the nodes then take from it is theirs to check; a file no YAML parser should be
    given (a FIFO, binary, an alias bomb, 100,000 nested brackets) stops here, before any
    node starts.
    """
    from caster_sim.user_files import load_yaml_file
    path = input_file(text)
    doc = load_yaml_file(path, '--params-file')
    if not isinstance(doc, dict):
        raise ParameterError(f'--params-file {text!r} is not a parameter file (a YAML mapping '
                             'of node names, as config/defaults.yaml)')
    return path


@argument_type
def real_time_factor(text: str) -> float:
    """Check the pace of the bench's simulation against its own limit (argparse type)."""
    from ..bench.definition import check_scenario
    try:
        x = float(text)
    except ValueError:
        x = text                 # not a number: check_scenario names it with the limit
    try:
        check_scenario(1, x)     # case 1 always passes: only the factor is checked here
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    return x


def register(subparsers) -> None:
    """Add ``caster-bench run`` to the sub-command parsers."""
    from ..bench.definition import BENCH_NODES
    optional = [n.name for n in BENCH_NODES if n.optional]
    p = subparsers.add_parser(
        'run', help='start the bench (simulator, treadmill, pendulum, detector) and run a '
        'scenario', description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    add_case(p, default=1)
    p.add_argument('--speed', type=number('speed', _SPEED), default=None, metavar='V',
                   help=f'roller speed set point [m/s], {_SPEED.range_text()} (default: the '
                   'treadmill default, 0)')
    p.add_argument('--real-time-factor', type=real_time_factor, default=1.0, metavar='F',
                   help='simulated seconds per wall second (default 1.0)')
    p.add_argument('--duration', type=number('duration', _DURATION), default=None,
                   metavar='S', help='stop S simulated seconds after the bench is ready '
                   '(default: run until Ctrl-C)')
    p.add_argument('--fire-at', type=number('fire_at', _FIRE_AT), nargs='+', default=[],
                   metavar='T',
                   help='fire the pendulum T simulated seconds after the bench is ready '
                   "(the speed is set then; the roller ramps at the treadmill's "
                   'acceleration, 2 m/s^2 by default); a fire refused while the pendulum '
                   're-arms is reported')
    p.add_argument('--bag-dir', default='bags', metavar='DIR', type=output_dir,
                   help='directory of the recording (default bags/; created if missing)')
    p.add_argument('--params-file', action='append', default=[], metavar='FILE.yaml',
                   type=params_file,
                   help='a further /**: parameter file for the nodes, after defaults.yaml '
                   'and the case file (e.g. from caster-bench identify or calibrate)')
    p.add_argument('--no-record', action='store_true',
                   help='do not record (same as --without mcap_recorder)')
    p.add_argument('--damper', type=actuator_value('gain'), default=None, metavar='G',
                   help='add the swivel damper (swivel_damper_node) to the bench: velocity '
                   'feedback gain G [N m s/rad], 0 to 100')
    p.add_argument('--yaw-gain', type=actuator_value('yaw_gain'), default=None, metavar='K',
                   help="with --damper: the damper's proportional gain on the yaw angle "
                   '[N m/rad], 0 to 1000 (default 0)')
    p.add_argument('--loop-delay', type=actuator_value('loop_delay_s'), default=None,
                   metavar='S', help="the simulator's declared loop delay loop_delay_s [s], 0 "
                   'to 0.05: a torque command acts S after the stamp of the Imu sample it '
                   "answers (default: the simulator's, 0.001, one Imu sample)")
    p.add_argument('--log-dir', default=None, metavar='DIR', type=output_dir,
                   help="write each node's output to DIR/<node>.log (default: this terminal); "
                   'refused if one of these logs exists already')
    p.add_argument('--ready-timeout', type=number('ready_timeout', _READY_TIMEOUT),
                   default=60.0, metavar='S',
                   help='wall seconds to wait for the nodes to come up (default 60)')
    if optional:
        p.add_argument('--without', action='append', default=[], choices=optional,
                       help='leave out an optional node')
    p.add_argument('--benchmark', '--bench', dest='benchmark', action='store_true',
                   help='benchmark the rig: defaults --case 1 --speed 2 --real-time-factor 4 '
                   '--duration 30 --fire-at 1, recorder on; then report the real-time factor '
                   'reached and the Imu samples lost by the detector and in the bag')
    p.add_argument('--json', action='store_true',
                   help='with --benchmark: print the figures as JSON')
    p.set_defaults(func=run)


_SAY_STREAM = [None]    # stdout, or stderr when --json keeps stdout for the JSON


def _say(text: str) -> None:
    print(f'caster-bench run: {text}', flush=True, file=_SAY_STREAM[0] or sys.stdout)


def run(args) -> int:
    """Run ``caster-bench run``; return the exit status."""
    if args.json and not args.benchmark:
        raise ParameterError('--json is the output of --benchmark; give both or neither')
    from ..bench.definition import RECORDER
    if args.no_record or RECORDER in getattr(args, 'without', []):
        refuse_unused(args, ('bag_dir',), 'without the recorder (--no-record, --without '
                      f'{RECORDER})')
    _SAY_STREAM[0] = sys.stderr if args.json else None
    if args.benchmark:
        args.speed = 2.0 if args.speed is None else args.speed
        args.duration = 30.0 if args.duration is None else args.duration
        args.fire_at = args.fire_at or [1.0]
        if args.real_time_factor == 1.0:
            args.real_time_factor = 4.0
    late = [t for t in args.fire_at if args.duration is not None and not t < args.duration]
    if late:
        raise ParameterError(f'fire_at={value_text(late[0])} s is not inside the scenario: it '
                             f'must be below duration={value_text(args.duration)} s')
    from caster_sim.ros.param_files import ParamFileError, check_files

    from ..bench.definition import bench_nodes
    from ..bench.processes import Bench, BenchError, config_dir
    try:   # as each node would at its start (rcl drops a value of another type silently)
        check_files(args.params_file)
    except ParamFileError as exc:
        raise ParameterError(str(exc)) from None
    if args.yaw_gain is not None and args.damper is None:
        raise ParameterError(f'--yaw-gain {value_text(args.yaw_gain)} is a gain of the '
                             'damper: give --damper G too')
    damper = None if args.damper is None else {
        'gain': args.damper, 'yaw_gain': 0.0 if args.yaw_gain is None else args.yaw_gain}
    loop = {} if args.loop_delay is None else {'loop_delay_s': args.loop_delay}

    stop = threading.Event()
    received = []
    timing: dict = {}

    def on_signal(signum, frame):
        if not stop.is_set():
            received.append(signal.Signals(signum).name)
        stop.set()

    without = set(getattr(args, 'without', []))
    if args.no_record:
        without.add(RECORDER)
    bag = None
    if RECORDER not in without:
        bag = os.path.join(os.path.abspath(args.bag_dir),
                           time.strftime(f'bench_case{args.case}_%Y%m%d_%H%M%S'))
        refuse_existing('--bag-dir', [bag])
    nodes = bench_nodes(args.case, args.real_time_factor, config_dir=config_dir(),
                        without=without, output_dir=os.path.dirname(bag or '.'),
                        bag_name=os.path.basename(bag or ''), damper=damper, loop=loop)
    # the user's files after the bench's (later files win); each node takes what it declares
    extra = tuple(os.path.abspath(f) for f in args.params_file)
    nodes = [dataclasses.replace(n, params_files=n.params_files + extra) if n.params_files
             else n for n in nodes]
    if args.log_dir is not None:
        refuse_existing('--log-dir', [args.log_dir / f'{n.name}.log' for n in nodes])
    if bag:
        os.makedirs(args.bag_dir, exist_ok=True)
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    # With --json, stdout carries the JSON only: the nodes' output goes to stderr.
    bench = Bench(nodes, log_dir=args.log_dir, output=sys.stderr if args.json else None)
    client = None
    code = 0
    try:
        _say(f'case {args.case}, real-time factor {args.real_time_factor:g}: starting '
             + ', '.join(f'{n.package}/{n.executable} (/{n.name})' for n in nodes))
        _say_parameters(nodes, damper, loop)
        bench.start()
        if bag:
            _say(f'recording to {bag}')
        from ..bench.client import DAMPER_ENDPOINTS, REQUIRED_ENDPOINTS, BenchClient
        client = BenchClient(on_verdict=lambda v: _say('verdict: ' + v.describe()),
                             required_endpoints=REQUIRED_ENDPOINTS
                             + (DAMPER_ENDPOINTS if damper else ()))
        code = _scenario(args, bench, client, stop, timing)
        det = client.detector_state()  # its current run's total (sample_loss, per run)
        if det is not None:
            timing['detector_imu_lost'] = det.imu_lost
    except BenchError as exc:      # also the client's errors (same class)
        _say(f'error: {exc}')
        code = 1
    finally:
        if client is not None:
            client.close()
        if received:
            _say(f'{received[0]}: stopping the bench')
        codes = bench.stop()
        bad = {k: c for k, c in codes.items() if c not in (0, None)}
        _say('stopped ' + ', '.join(f'/{k} ({c})' for k, c in codes.items()))
        if bad and code == 0 and not received:
            code = 1
        if code == 1 and 2 in codes.values():
            code = 2     # a node refused its parameters: bad input, said in its one line
        for s, h in old.items():
            signal.signal(s, h)
        if bag:
            _say(f'bag: {bag}' if os.path.isdir(bag) else f'no bag was written at {bag}')
    if args.benchmark and code == 0:
        return _report_benchmark(args, timing, bag)
    return code


def _say_parameters(nodes, damper, loop) -> None:
    """Say which parameter files each node reads (later ones win) and the -p values given."""
    groups: dict[tuple, list[str]] = {}
    for n in nodes:
        groups.setdefault(n.params_files, []).append(f'/{n.name}')
    for files, names in groups.items():
        if files:
            _say(f'parameter files of {", ".join(names)} (later ones win): '
                 + ', '.join(files))
    if damper:
        _say(f"swivel damper: gain {damper['gain']:g} N m s/rad, yaw gain "
             f"{damper['yaw_gain']:g} N m/rad")
    if loop:
        _say(f"loop delay of /caster_sim: {loop['loop_delay_s']:g} s")


def _report_benchmark(args, timing: dict, bag: str | None) -> int:
    """Real-time factor reached, and Imu samples lost by the detector and in the bag.

    Exit 1 unless the bag holds every sample the simulator published (also when that
    cannot be known).
    """
    from ..analysis.hits import load
    from ._common import print_json

    wall = timing['wall_end'] - timing['wall_ready']
    sim = timing['sim_end'] - timing['sim_ready']
    out = {'real_time_factor': sim / wall if wall > 0 else None,
           'target_real_time_factor': args.real_time_factor,
           'simulated_s': sim, 'wall_s': wall,
           'detector_imu_lost': timing.get('detector_imu_lost')}
    if bag and os.path.isdir(bag):
        # The bench's one definition (sample_loss): per simulator run, sequence numbers,
        # each run's end against its last /clock.
        loss = load(bag).imu_loss
        out.update({'bag': bag, 'imu_in_bag': loss.received if loss else 0,
                    'imu_lost': loss.total if loss else None,
                    'imu_lost_at_least': loss.known if loss else None,
                    'imu_loss': loss.describe() if loss else 'no Imu samples in the bag'})
    else:
        out.update({'bag': None, 'imu_lost': out['detector_imu_lost'],
                    'imu_loss': 'no bag: counted by the detector only'})
    if args.json:
        print_json(out)
    else:
        _say(f"benchmark: real-time factor {out['real_time_factor']:.2f} "
             f"(target {args.real_time_factor:g}); Imu in the bag: {out['imu_loss']}; "
             + (f"{out['detector_imu_lost']} lost by the detector in its current run"
                if out['detector_imu_lost'] is not None
                else 'the detector said nothing of its losses'))
    return 0 if out['imu_lost'] == 0 else 1


def _scenario(args, bench, client, stop, timing) -> int:
    from ..bench.client import FireRefused
    deadline = time.monotonic() + args.ready_timeout
    while client.missing():
        bench.check()
        if stop.is_set():
            return 0
        if time.monotonic() > deadline:
            _say(f'error: bench not ready after {args.ready_timeout:g} s: no '
                 + ', '.join(client.missing()))
            return 1
        time.sleep(0.05)
    t0 = client.now()
    timing.update(wall_ready=time.monotonic(), sim_ready=t0)
    _say(f'bench ready at t={t0:.3f} s (simulated): the scenario starts')
    if args.speed is not None:
        client.set_speed(args.speed)
        _say(f'treadmill speed set to {args.speed:g} m/s')
    fires = [t0 + t for t in sorted(args.fire_at)]
    end = math.inf if args.duration is None else t0 + args.duration
    while not stop.is_set():
        bench.check()
        now = client.now()
        if now >= end:
            timing.update(wall_end=time.monotonic(), sim_end=now)
            _say(f'scenario over at t={now:.3f} s (simulated)')
            break
        if fires and now >= fires[0]:
            fires.pop(0)
            try:
                t_hit = client.fire()
                _say(f'fired at t={now:.3f} s: hit at t={t_hit:.6f} s')
            except FireRefused as exc:
                _say(f'fire at t={now:.3f} s: {exc.message}')
        time.sleep(0.01)
    seen = {round(v.t_hit, 5) for v in client.outcomes}   # unjudged ones are said too
    pending = [t for (t, _, _) in client.hits if round(t, 5) not in seen]
    for t in pending:
        _say(f'no verdict yet for the hit at t={t:.6f} s (the scenario ended first)')
    return 0
