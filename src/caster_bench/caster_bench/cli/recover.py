"""`caster-bench recover BAG`: make a proper bag out of one whose recorder was killed.

Every <bag>_N.mcap without summary is read up to its last complete record and rewritten
(atomically) with its summary and index; metadata.yaml is rebuilt from what the files
hold, keeping the recorder's loss counts. Files that are already complete are left as they
are. With ``-o OUT`` the recovered bag goes to the new directory OUT and BAG stays
untouched (e.g. when BAG's disk is full). Exit code 0; 2 when BAG is not a bag or OUT
exists.
"""

from __future__ import annotations

import argparse


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "recover", help="rewrite a killed recording into a proper bag (summary, metadata.yaml)",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", metavar="BAG", help="bag directory")
    p.add_argument("-o", "--output", metavar="OUT", default=None,
                   help="write the recovered bag to this new directory instead of in place")
    p.set_defaults(func=recover)


def recover(args) -> int:
    from ..bag.recover import recover as _recover
    try:
        report = _recover(args.bag, args.output)
    except FileExistsError as exc:
        print(f"caster-bench recover: error: {exc.filename or args.output} exists "
              "(never overwritten)", flush=True)
        return 2
    except (FileNotFoundError, NotADirectoryError) as exc:
        print(f"caster-bench recover: error: {exc}", flush=True)
        return 2
    for f in report.files:
        if f.rewritten:
            why = f" (read up to: {f.stopped_because})" if f.stopped_because else ""
            print(f"recovered {f.path}: {f.messages} messages{why}", flush=True)
        else:
            print(f"complete  {f.path}: {f.messages} messages", flush=True)
    print(f"bag {report.bag_dir}: {report.messages} messages, metadata.yaml rewritten",
          flush=True)
    return 0
