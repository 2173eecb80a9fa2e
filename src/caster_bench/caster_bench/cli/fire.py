"""`caster-bench fire`: fire the pendulum of the running bench and print its answer.

Calls /pendulum/fire (std_srvs/srv/Trigger) on the bench of this ROS_DOMAIN_ID. Exit code 0
when the simulator applied the hit (printed with its simulated time, from the
simulator's acknowledgement), 1 when the pendulum refused (still swinging: the answer says
when it can fire again; no simulator; the simulator rejected the hit), 3 when no pendulum
answered within the timeout. With --wait-verdict it then waits for the detector's
verdict on that hit and prints it too.
"""

from __future__ import annotations

import argparse

from caster_sim.physics.params import ParamSpec

from ._common import number, refuse_unused

EXIT_REFUSED = 1
EXIT_NO_PENDULUM = 3
_TIMEOUT = ParamSpec('s', 'timeout', 0.0, 3600.0, low_open=True)


def register(subparsers) -> None:
    """Add ``caster-bench fire`` to the sub-command parsers."""
    p = subparsers.add_parser(
        'fire', help='fire the pendulum of the running bench (/pendulum/fire)',
        description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--timeout', type=number('timeout', _TIMEOUT), default=10.0, metavar='S',
                   help='wall seconds to wait for /pendulum/fire (default 10)')
    p.add_argument('--wait-verdict', action='store_true',
                   help="then wait for /shimmy_detector's verdict on this hit and print it")
    p.add_argument('--verdict-timeout', type=number('verdict_timeout', _TIMEOUT), default=120.0,
                   metavar='S',
                   help='with --wait-verdict: wall seconds to wait for the verdict (default '
                        '120)')
    p.set_defaults(func=fire)


def fire(args) -> int:
    """Run ``caster-bench fire``; return the exit status."""
    _TIMEOUT.check('timeout', args.timeout)
    _TIMEOUT.check('verdict_timeout', args.verdict_timeout)
    if not args.wait_verdict:
        refuse_unused(args, ('verdict_timeout',), 'without --wait-verdict')
    from ..bench.client import BenchClient, BenchError, BenchTimeout, FireRefused
    with BenchClient(use_sim_time=False) as client:
        try:
            ack = client.fire_ack(args.timeout)
        except FireRefused as exc:
            print(exc.message, flush=True)
            return EXIT_REFUSED
        except BenchTimeout as exc:
            print(f'caster-bench fire: no pendulum: {exc}', flush=True)
            return EXIT_NO_PENDULUM
        print(ack.reason, flush=True)
        if args.wait_verdict:
            try:
                verdict = client.wait_verdict(ack.t_applied, args.verdict_timeout)
            except BenchError as exc:
                print(f'caster-bench fire: {exc}', flush=True)
                return 1
            print('verdict: ' + verdict.describe(), flush=True)
    return 0
