"""`caster-bench report`: regenerate docs/reproduction.md and its figures."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from caster_sim.physics.params import ParameterError


def register(sub) -> None:
    p = sub.add_parser("report", help="regenerate the reproduction report (docs/reproduction.md)",
                       description="Compute each finding of the paper with the physics core "
                       "(and, if given, the ROS bench's occurrence speeds) and write the "
                       "report with its figures.")
    p.add_argument("--bench-json", metavar="FILE",
                   help="output of `caster-bench occurrence --case all --json` to include")
    p.add_argument("--out", default="docs/reproduction.md", help="report file")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args) -> int:
    from caster_bench.chart.cache import ResultCache, default_cache_dir
    from caster_bench.chart.sweep import ProcessExecutor, Progress, SweepEngine
    from caster_bench.reproduction import build_report, render

    bench = None
    if args.bench_json:
        try:
            bench = json.loads(Path(args.bench_json).read_text())
        except (OSError, ValueError) as exc:
            raise ParameterError(f"--bench-json {args.bench_json!r}: cannot read it ({exc})")
        if not isinstance(bench, list) or not all("case" in b for b in bench):
            raise ParameterError(f"--bench-json {args.bench_json!r} is not the JSON list of "
                                 "`caster-bench occurrence --json`")
    out = Path(args.out)
    figures = out.parent / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    engine = SweepEngine(ProcessExecutor(), cache=ResultCache(default_cache_dir()),
                         progress=Progress(enabled=not args.quiet))
    try:
        rep = build_report(engine, bench, figures)
    finally:
        engine.close()
    command = "caster-bench report" + (f" --bench-json {args.bench_json}" if bench else "")
    out.write_text(render(rep, command))
    print(f"wrote {out} and {len(rep.figures)} figures in {figures}", file=sys.stderr)
    return 0
