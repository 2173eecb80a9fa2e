"""`caster-bench run`: start the whole bench, run a scenario, stop everything cleanly.

The nodes of the bench (caster_bench.bench.definition.BENCH_NODES: the simulator, the
treadmill, the pendulum and the detector) start as separate processes, resolved from the
ament index as `ros2 run` does, each with --params-file defaults.yaml and the case file from
share/caster_sim/config. The simulator publishes /clock at the real-time factor; every other
node runs on that simulated time. Once every node answers and hears the others (the
scenario's time zero), the speed is set on /treadmill (a parameter call), the pendulum fires
at the given simulated times after that, and each verdict of /shimmy_detector is printed.
At the end of --duration (simulated seconds after time zero), on Ctrl-C (SIGINT) or
SIGTERM, all nodes are stopped (SIGINT, then SIGTERM/SIGKILL after a timeout) and the exit
code is 0; it is 1 if a node died or the bench did not come up.
"""

from __future__ import annotations

import argparse
import math
import signal
import threading
import time

from caster_sim.physics.params import ParameterError, ParamSpec, SPEED_MAX_MPS

_CASE_HELP = 'Table II case preset, 1 to 7 (default 1)'
_DURATION = ParamSpec('s', 'scenario duration (simulated)', 0.0, 1.0e6, low_open=True)
_FIRE_AT = ParamSpec('s', 'simulated time of a fire', 0.0, 1.0e6)
_SPEED = ParamSpec('m/s', 'roller speed set point', 0.0, SPEED_MAX_MPS)


def register(subparsers) -> None:
    from ..bench.definition import BENCH_NODES
    optional = [n.name for n in BENCH_NODES if n.optional]
    p = subparsers.add_parser(
        'run', help='start the bench (simulator, treadmill, pendulum, detector) and run a '
        'scenario', description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--case', type=int, default=1, help=_CASE_HELP)
    p.add_argument('--speed', type=float, default=None, metavar='V',
                   help='roller speed set point [m/s], 0 to 15 (default: the treadmill '
                   'default, 0)')
    p.add_argument('--real-time-factor', type=float, default=1.0, metavar='F',
                   help='simulated seconds per wall second (default 1.0)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop S simulated seconds after the bench is ready (default: run '
                   'until Ctrl-C)')
    p.add_argument('--fire-at', type=float, nargs='+', default=[], metavar='T',
                   help='fire the pendulum T simulated seconds after the bench is ready '
                   '(the speed is set then; the roller ramps at the treadmill\'s '
                   'acceleration, 2 m/s^2 by default); a fire refused while the pendulum '
                   're-arms is reported')
    p.add_argument('--log-dir', default=None, metavar='DIR',
                   help="write each node's output to DIR/<node>.log (default: this terminal)")
    p.add_argument('--ready-timeout', type=float, default=60.0, metavar='S',
                   help='wall seconds to wait for the nodes to come up (default 60)')
    if optional:
        p.add_argument('--without', action='append', default=[], choices=optional,
                       help='leave out an optional node')
    p.set_defaults(func=run)


def _check(args) -> None:
    if not 1 <= args.case <= 7:
        raise ParameterError(f'case={args.case} is not a Table II case; allowed cases 1 to 7')
    if args.speed is not None:
        _SPEED.check('speed', args.speed)
    rtf = args.real_time_factor
    if not (math.isfinite(rtf) and 0.0 < rtf <= 100.0):
        raise ParameterError(f'real_time_factor={rtf:g} is outside the allowed range (0, 100]')
    if args.duration is not None:
        _DURATION.check('duration', args.duration)
    for t in args.fire_at:
        _FIRE_AT.check('fire_at', t)
    ParamSpec('s', 'ready timeout', 0.0, 3600.0, low_open=True).check(
        'ready_timeout', args.ready_timeout)


def _say(text: str) -> None:
    print(f'caster-bench run: {text}', flush=True)


def run(args) -> int:
    _check(args)
    from ..bench.definition import bench_nodes
    from ..bench.processes import Bench, BenchError, config_dir

    stop = threading.Event()
    received = []

    def on_signal(signum, frame):
        if not stop.is_set():
            received.append(signal.Signals(signum).name)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes = bench_nodes(args.case, args.real_time_factor, config_dir=config_dir(),
                        without=getattr(args, 'without', []))
    bench = Bench(nodes, log_dir=args.log_dir)
    client = None
    code = 0
    try:
        _say(f'case {args.case}, real-time factor {args.real_time_factor:g}: starting '
             + ', '.join(f'{n.package}/{n.executable} (/{n.name})' for n in nodes))
        bench.start()
        from ..bench.client import BenchClient
        client = BenchClient(on_verdict=lambda v: _say('verdict: ' + v.describe()))
        code = _scenario(args, bench, client, stop)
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
        for s, h in old.items():
            signal.signal(s, h)
    return code


def _scenario(args, bench, client, stop) -> int:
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
    seen = {round(v.t_hit, 5) for v in client.verdicts}
    pending = [t for (t, _, _) in client.hits if round(t, 5) not in seen]
    for t in pending:
        _say(f'no verdict yet for the hit at t={t:.6f} s (the scenario ended first)')
    return 0

