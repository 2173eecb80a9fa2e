"""`caster-bench analyze BAG`: every pendulum hit of a recorded run, judged again.

The samples are split into simulator runs (a restarted simulator is a new run, as the
detector splits them live), and every hit the simulator acknowledged as applied
(/caster_sim/hit_ack) is judged again by the detector's own engine, fed what the detector
had (its recorded /shimmy/verdict says where its view began and where the
acknowledgement came): the replayed verdict must equal the recorded one field by field
(outcome, verdict time, amplitude, frequency, roller speed, Imu samples missing in the
window). Each row names its run. A true disagreement is printed on stderr and the exit
code is 1; where the inputs differ (the bag lacks samples the detector had, or the other
way round) the row says so instead. Per hit also: the roller speed at the hit
(/caster/state of its run), the peak amplitude, dominant frequency and envelope growth (+)
or decay (-) rate of the response. The criterion's parameters are the detector's own as
recorded on /diagnostics (--threshold, --duration, --window judge with others, and then
nothing is compared). ``--json`` prints one JSON object per hit, one per line; ``--plot
DIR`` writes hit_NN.png (lateral acceleration against time, one per hit) and
spectrum.png. A bag without acknowledgements falls back to the announced hits
(/pendulum/hit) and says so. The Imu samples missing from the bag are counted per run by
sequence number, each run's end against its last /clock ("0 lost" only when every sample
the simulator published is there; "end unknown" when the recording did not end cleanly).
Damage in the files (bad magic, damaged chunks, a cut-off end, metadata.yaml) is printed
on stderr as DAMAGED: the analysis covers what is readable. Exit code 0; 1 on a
disagreement; 3 when the bag is damaged; 2 on bad input (not a bag, nothing readable, no
Imu samples).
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
                   default=None, metavar='M/S2',
                   help="criterion amplitude threshold (default: the detector's as recorded, "
                   f'else {THRESHOLD_MPS2})')
    p.add_argument('--duration', type=number('duration', _POSITIVE['duration']), default=None,
                   metavar='S',
                   help=f"criterion duration (default: the detector's, else {DURATION_S})")
    p.add_argument('--window', type=number('window', _POSITIVE['window']), default=None,
                   metavar='S', help='criterion amplitude window, shorter than the duration '
                   f"(default: the detector's, else {WINDOW_S})")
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
    window = WINDOW_S if args.window is None else args.window
    duration = DURATION_S if args.duration is None else args.duration
    if not window < duration:
        raise ParameterError(f'window={value_text(window)} s must be shorter than '
                             f'duration={value_text(duration)} s (the amplitude window '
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
    ns = np.sort(rec.streams.imu_ns)
    step = float(np.median(np.diff(ns))) * 1e-9 if ns.size > 1 else 0.0
    if args.window is not None and step > 0.0 and args.window < step:
        raise ParameterError(f'window={value_text(args.window)} s is shorter than one Imu '
                             f'sample interval of the bag ({step:.3g} s)')
    hits = analyze(rec, args.threshold, args.duration, args.window)
    if not rec.samples:
        print(f'caster-bench analyze: error: {args.bag}: no {args.imu_topic} samples in the '
              'bag, nothing to analyze', file=sys.stderr, flush=True)
        return 2
    explicit = any(getattr(args, n) is not None for n in _POSITIVE)
    out = sys.stderr if args.json else sys.stdout
    print(f'Imu samples: {rec.imu_loss.describe()}', file=out, flush=True)
    if rec.hit_source != HIT_ACK_TOPIC:
        print(f'note: no {HIT_ACK_TOPIC} in the bag: the hits are the announced ones on '
              f'{rec.hit_source} (whether the simulator applied them is not recorded)',
              file=out, flush=True)
    if explicit and rec.has_detector:
        print("note: judged with the given criterion's parameters, not the detector's: "
              'the recorded verdicts are not compared', file=out, flush=True)
    for why in rec.rejected:
        print(f'note: not analysed: {why}', file=out, flush=True)
    if args.json:
        for h in hits:
            print(json.dumps(h.to_dict()), flush=True)
    else:
        print(f'{args.bag}: {len(hits)} hit(s), {rec.samples} Imu samples in '
              f'{len(rec.runs)} simulator run(s)', flush=True)
        for r in rec.runs:
            print(f'  run {r.index}: {r.t.size} samples from t={r.t[0]:.3f} to '
                  f'{r.t[-1]:.3f} s', flush=True)
        for h in hits:
            verdict = ('agree' if h.agree else ('DISAGREE' if h.agree is False else 'n/a'))
            print(f'hit {h.index} (run {h.run or "?"}): t={h.t_hit_s:.4f} s, pulse '
                  f'{h.pulse_peak_N:g} N for {h.pulse_duration_s * 1e3:g} ms, roller '
                  f'{_fmt(h.roller_speed_mps)} m/s\n'
                  f"  detector: {h.detector_outcome or 'n/a'} ({h.detector_source or 'none'}"
                  f'), replayed: {h.recomputed_outcome or "n/a"} at '
                  f't={_fmt(h.recomputed_verdict_time_s)} s -> {verdict}\n'
                  f'  amplitude {_fmt(h.amplitude_mps2)} m/s^2 (peak '
                  f"{_fmt(h.peak_amplitude_mps2)}), frequency {_fmt(h.frequency_hz, '{:.2f}')}"
                  f" Hz, envelope rate {_fmt(h.envelope_rate_per_s, '{:+.3f}')} 1/s, "
                  f'{h.samples} samples', flush=True)
            for n in h.notes:
                print(f'  note: {n}', flush=True)
            for d in h.differences:
                print(f'  differs: {d}', flush=True)
    if plots is not None:
        from ..analysis.hit_plots import plot_hits
        for path in plot_hits(rec, hits, plots):
            print(f'wrote {path}', file=sys.stderr if args.json else sys.stdout, flush=True)
    bad = [] if explicit else [h for h in hits if h.agree is False or h.detector_verdicts > 1]
    for h in bad:
        what = (f'{h.detector_verdicts} verdicts recorded for one hit'
                if h.detector_verdicts > 1 else
                f'the detector said {h.detector_outcome}, its engine replayed over the bag '
                f'says {h.recomputed_outcome}' + (f' ({"; ".join(h.differences)})'
                                                  if h.differences else ''))
        print(f'caster-bench analyze: DISAGREEMENT at hit {h.index} (run {h.run}, '
              f't={h.t_hit_s:.4f} s): {what}', file=sys.stderr, flush=True)
    for p in rec.damage:
        print(f'caster-bench analyze: DAMAGED: {p}', file=sys.stderr, flush=True)
    if rec.damage:
        return DAMAGED
    return 1 if bad else 0
