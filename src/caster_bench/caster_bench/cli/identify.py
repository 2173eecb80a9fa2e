"""`caster-bench identify`: c_A and mu_theta from a free swing recorded on the swivel rig.

Reads the accelerometer of the swing (default topic /swivel_rig/imu) and the rig's
geometry the node recorded (/swivel_rig/geometry; --set overrides it, or gives it for a
bag without one), and reports two methods: a fit of the whole free decay with the rig
model (the result) and the paper's least squares near the vertical on the integrated
acceleration (Sec. IV-A), each with 95 % intervals, the residual and warnings when the
record cannot separate viscous and Coulomb friction.
"""

from __future__ import annotations

import argparse
import os

from caster_sim.physics.params import ParameterError, ParamSpec
from caster_sim.physics.swivel_rig import ALL_SPECS, GEOMETRY, RigParams, RigSimulator

from ..outputs import OutputFolder
from ._common import argument_type, number, output_dir, output_file, parse_set, print_json

PLOTS = ('identify_free_decay.png', 'identify_paper.png')

_WINDOW = ParamSpec('rad', 'near-vertical window of the paper method', 0.0, 0.5,
                    low_open=True)


def register(sub) -> None:
    """Add ``caster-bench identify`` to the sub-command parsers."""
    p = sub.add_parser('identify', help='measure c_A and mu_theta from a swivel-rig swing',
                       description=__doc__.split('\n\n', 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('bag', metavar='BAG', help='bag directory (or .mcap file) of the swing')
    p.add_argument('--topic', default=None, metavar='T',
                   help='sensor_msgs/Imu topic of the pendulum accelerometer '
                   '(default /swivel_rig/imu)')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   type=argument_type(_geometry_setting),
                   help=f'rig geometry (SI units), over the recorded one: {", ".join(GEOMETRY)}')
    p.add_argument('--window', type=number('window', _WINDOW), default=None, metavar='RAD',
                   help='near-vertical window of the paper method (default 0.02 rad)')
    p.add_argument('--json', action='store_true', help='print the result as JSON')
    p.add_argument('--plot', metavar='DIR', type=output_dir,
                   help=f'write the fit and the paper method plots ({", ".join(PLOTS)}; '
                   'its own earlier plots there are replaced, no other file)')
    p.add_argument('--write-params', metavar='FILE.yaml', type=output_file(),
                   help='write c_A and mu_theta as a /**: parameter file for sim_node '
                   '(never over an existing file)')
    p.set_defaults(func=run)


def _geometry_setting(item: str) -> tuple[str, float]:
    """One --set NAME=VALUE of the rig geometry, checked against its range."""
    name, sep, value = item.partition('=')
    if not sep or name not in GEOMETRY:
        raise ParameterError(f'--set {item!r}: expected NAME=VALUE with NAME one of '
                             f'{", ".join(GEOMETRY)}')
    return name, ALL_SPECS[name].check(name, value)


def _geometry(swing, given: dict[str, float]) -> tuple[RigParams, str]:
    recorded = {k: v for k, v in (swing.geometry or {}).items() if k in GEOMETRY}
    source = 'recorded in the bag' if recorded else 'defaults of the rig'
    if given:
        source += ', with --set ' + ', '.join(given)
    return RigParams().replace(**{**recorded, **given}), source


def run(args) -> int:
    """Run ``caster-bench identify``; return the exit status."""
    from ..identify.records import RIG_IMU_TOPIC, load_swing, write_params
    from ..identify.swivel import NEAR_VERTICAL_RAD, identify

    window = NEAR_VERTICAL_RAD if args.window is None else args.window
    given = parse_set(args.set)            # pairs checked while parsing; each once
    plots = OutputFolder(args.plot, '--plot', 'identify') if args.plot else None
    if plots is not None:
        plots.check(PLOTS)                 # before the work, not after it
    swing = load_swing(args.bag, args.topic or RIG_IMU_TOPIC)
    rig, source = _geometry(swing, given)
    best, paper = identify(swing, rig, window)
    out = best.as_dict()
    out['methods'] = [best.as_dict(), paper.as_dict()]
    out['rig'] = {k: getattr(rig, k) for k in GEOMETRY}
    out['rig_source'] = source
    out['bag'] = os.path.abspath(args.bag)
    if args.write_params:
        write_params(str(args.write_params), {'c_A': best.c_A, 'mu_theta': best.mu_theta},
                     f'c_A [N m s/rad] and mu_theta [-] identified from {out["bag"]}\n'
                     f'by caster-bench identify ({best.method});\n'
                     f'mu_theta reads N_W = W l_N with W = {rig.W:g} N, l_N = {rig.l_N:g} m')
        out['params_file'] = os.path.abspath(args.write_params)
    if plots is not None:
        out['plots'] = _plots(plots, swing, rig, best, paper, window)
    if args.json:
        print_json(out)
        return 0
    print(f'swing in {out["bag"]} (rig geometry {source})')
    for e in (best, paper):
        print(f'  {e.method}:')
        print(f'    c_A      = {e.c_A:.6g} N m s/rad, 95 % [{e.c_A_ci95[0]:.6g}, '
              f'{e.c_A_ci95[1]:.6g}]')
        print(f'    mu_theta = {e.mu_theta:.6g}, 95 % [{e.mu_theta_ci95[0]:.6g}, '
              f'{e.mu_theta_ci95[1]:.6g}]')
        print(f'    residual rms {e.residual_rms:.3g} {e.extra["residual_unit"]} over '
              f'{e.samples_used} samples; correlation of the two {e.correlation:+.3f}')
        for w in e.warnings:
            print(f'    warning: {w}')
    for key in ('params_file', 'plots'):
        if key in out:
            print(f'  {key.replace("_", " ")}: {out[key]}')
    return 0


def _plots(folder: OutputFolder, swing, rig, best, paper, window) -> list[str]:
    import numpy as np
    from ..figures import plt, save_figure
    from ..identify.swivel import find_release, integrate_swing

    sim = RigSimulator(rig.replace(c_A=best.c_A, mu_theta=best.mu_theta,
                                   release_angle=best.extra['release_angle_rad']),
                       t0=best.extra['release_time_s'])
    sim.release()
    keep = swing.t >= best.extra['release_time_s']
    model = sim.advance(swing.t[keep]).accel
    fig, ax = plt.subplots(figsize=(8, 3.2), dpi=120)
    ax.plot(swing.t, swing.accel[:, 0], lw=0.5, color='tab:blue', label='recorded f_x')
    ax.plot(swing.t[keep], model[:, 0], lw=0.8, color='tab:red', ls='--',
            label='fitted model')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('tangential reading [m/s²]')
    ax.set_title(f'free decay: c_A = {best.c_A:.4g} N m s/rad, mu_theta = {best.mu_theta:.4g}')
    ax.legend(loc='upper right', fontsize=8)
    paths = [str(save_figure(fig, folder.path / PLOTS[0], folder=folder))]

    rel = find_release(swing, rig)
    t, phi, om, al = integrate_swing(swing, rig, rel)
    near = np.abs(phi) <= window
    fig, ax = plt.subplots(figsize=(5, 4), dpi=120)
    ax.plot(om[near], rig.J * al[near], '.', ms=2, color='tab:blue',
            label=f'|phi| <= {window:g} rad')
    w = np.linspace(om[near].min(), om[near].max(), 200)
    ax.plot(w, -paper.c_A * w - np.sign(w) * paper.mu_theta * rig.N_W, color='tab:red',
            label='least squares')
    ax.set_xlabel('phi_dot [rad/s] (integrated)')
    ax.set_ylabel('J phi_ddot [N m]')
    ax.set_title('paper method near the vertical')
    ax.legend(fontsize=8)
    paths.append(str(save_figure(fig, folder.path / PLOTS[1], folder=folder)))
    return paths
