"""`caster-bench analyze BAG`: every pendulum hit of a recorded run, analysed.

Per hit (/pendulum/hit): roller speed (/treadmill/speed), the detector's verdict
(/shimmy/verdict, else /shimmy/detected), and from the raw Imu samples
(/caster/imu, linear_acceleration.y): amplitude, dominant frequency, envelope growth (+) or
decay (-) rate, and the paper's ten-second criterion recomputed with caster_sim.physics.shimmy.
The recomputed verdict must agree with the detector's: a disagreement is printed on
stderr and the exit code is 1. ``--json`` prints one JSON object per hit, one per line;
``--plot DIR`` writes hit_NN.png (lateral acceleration against time, one per hit) and
spectrum.png. The hits are those the simulator acknowledged as applied
(/caster_sim/hit_ack); a bag without acknowledgements falls back to the announced hits
(/pendulum/hit) and says so. The Imu samples missing from the bag are counted by
sequence number and checked at the end against the last /clock ("0 lost" only when every
sample the simulator published is there). Damage in the files (bad magic, damaged chunks,
a cut-off end, metadata.yaml) is printed on stderr as DAMAGED: the analysis covers what
is readable. Exit code 0; 1 on a disagreement; 3 when the bag is damaged; 2 on bad
input (not a bag, nothing readable, no Imu samples).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from caster_sim.physics.params import ParameterError, ParamSpec, value_text

from ..outputs import OutputFolder
from ._common import number, output_dir
from .info import DAMAGED
from caster_sim.physics.shimmy import DURATION_S, THRESHOLD_MPS2, WINDOW_S

_POSITIVE = {
    'threshold': ParamSpec('m/s^2', 'amplitude threshold', 0.0, 1e6, low_open=True),
    'duration': ParamSpec('s', 'criterion duration', 0.0, 1e6, low_open=True),
    'window': ParamSpec('s', 'amplitude window', 0.0, 1e3, low_open=True),
}


def register(subparsers) -> None:
    """Add ``caster-bench analyze`` to the sub-command parsers."""
    p = subparsers.add_parser(
        'analyze', help='per-hit analysis of a recorded bag (verdicts, amplitude, frequency)',
        description=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', help='bag directory (or one .mcap file)')
    p.add_argument('--json', action='store_true', help='one JSON object per hit, per line')
    p.add_argument('--plot', metavar='DIR', default=None, type=output_dir,
                   help='write the plots to DIR (hit_NN.png, spectrum.png; its own earlier '
                   'plots there are replaced, no other file)')
    p.add_argument('--threshold', type=number('threshold', _POSITIVE['threshold']),
                   default=THRESHOLD_MPS2, metavar='M/S2',
                   help=f'criterion amplitude threshold (default {THRESHOLD_MPS2}, as the '
                   "detector's parameter)")
    p.add_argument('--duration', type=number('duration', _POSITIVE['duration']),
                   default=DURATION_S, metavar='S',
                   help=f'criterion duration (default {DURATION_S})')
    p.add_argument('--window', type=number('window', _POSITIVE['window']), default=WINDOW_S,
                   metavar='S', help=f'criterion amplitude window (default {WINDOW_S}), shorter '
                   'than the duration')
    p.add_argument('--imu-topic', default='/caster/imu', help='default /caster/imu')
    p.set_defaults(func=analyze)


def _fmt(v, spec='{:.3f}'):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return 'n/a'
    if isinstance(v, bool):
        return 'shimmy' if v else 'no shimmy'
    return spec.format(v)


def analyze(args) -> int:
    """Run ``caster-bench analyze``; return the exit status."""
    if not args.window < args.duration:
        raise ParameterError(f'window={value_text(args.window)} s must be shorter than '
                             f'duration={value_text(args.duration)} s (the amplitude window '
                             "lies inside the criterion's duration)")
    from caster_sim.ros.contract import HIT_ACK_TOPIC

    from ..analysis.hit_plots import plot_names
    from ..analysis.hits import analyze, load
    from ..bag.reader import BagInputError
    plots = None
    if args.plot is not None:
        plots = OutputFolder(args.plot, '--plot', 'analyze')
        plots.check(plot_names(plots.path))        # before the work, not after it
    try:
        rec = load(args.bag, imu_topic=args.imu_topic)
    except BagInputError as exc:
        print(f'caster-bench analyze: error: {exc}', file=sys.stderr, flush=True)
        return 2
    if rec.imu_t.size > 1 and args.window < float(np.median(np.diff(rec.imu_t))):
        raise ParameterError(f'window={value_text(args.window)} s is shorter than one Imu '
                             f'sample interval of the bag ({np.median(np.diff(rec.imu_t)):.3g} '
                             's)')
    hits = analyze(rec, args.threshold, args.duration, args.window)
    if not rec.imu_t.size:
        print(f'caster-bench analyze: error: {args.bag}: no {args.imu_topic} samples in the '
              'bag, nothing to analyze', file=sys.stderr, flush=True)
        return 2
    out = sys.stderr if args.json else sys.stdout
    print(f'Imu samples: {rec.imu_loss.describe()}', file=out, flush=True)
    if rec.hit_source != HIT_ACK_TOPIC:
        print(f'note: no {HIT_ACK_TOPIC} in the bag: the hits are the announced ones on '
              f'{rec.hit_source} (whether the simulator applied them is not recorded)',
              file=out, flush=True)
    for why in rec.rejected:
        print(f'note: not analysed: {why}', file=out, flush=True)
    if args.json:
        for h in hits:
            print(json.dumps(h.to_dict()), flush=True)
    else:
        print(f'{args.bag}: {len(hits)} hit(s), {rec.imu_t.size} Imu samples'
              + (f' from t={rec.imu_t[0]:.3f} to {rec.imu_t[-1]:.3f} s' if rec.imu_t.size
                 else ''), flush=True)
        for h in hits:
            print(f'hit {h.index}: t={h.t_hit_s:.4f} s, pulse {h.pulse_peak_N:g} N for '
                  f'{h.pulse_duration_s * 1e3:g} ms, roller {_fmt(h.roller_speed_mps)} m/s\n'
                  f"  detector: {h.detector_outcome or 'n/a'} ({h.detector_source or 'none'}), "
                  f'recomputed: {_fmt(h.recomputed_shimmy)} at '
                  f't={_fmt(h.recomputed_verdict_time_s)} s'
                  f" -> {'agree' if h.agree else ('DISAGREE' if h.agree is False else 'n/a')}\n"
                  f'  amplitude {_fmt(h.amplitude_mps2)} m/s^2 (peak '
                  f"{_fmt(h.peak_amplitude_mps2)}), frequency {_fmt(h.frequency_hz, '{:.2f}')}"
                  f" Hz, envelope rate {_fmt(h.envelope_rate_per_s, '{:+.3f}')} 1/s, "
                  f'{h.samples} samples', flush=True)
            for n in h.notes:
                print(f'  note: {n}', flush=True)
    if plots is not None:
        from ..analysis.hit_plots import plot_hits
        for path in plot_hits(rec, hits, plots):
            print(f'wrote {path}', file=sys.stderr if args.json else sys.stdout, flush=True)
    bad = [h for h in hits if h.agree is False]
    for h in bad:
        print(f'caster-bench analyze: DISAGREEMENT at hit {h.index} (t={h.t_hit_s:.4f} s): '
              f'detector says {_fmt(h.detector_shimmy)}, the criterion recomputed from the '
              f'raw Imu samples says {_fmt(h.recomputed_shimmy)}', file=sys.stderr, flush=True)
    for p in rec.damage:
        print(f'caster-bench analyze: DAMAGED: {p}', file=sys.stderr, flush=True)
    if rec.damage:
        return DAMAGED
    return 1 if bad else 0
