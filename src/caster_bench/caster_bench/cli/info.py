"""`caster-bench info BAG`: what a bag holds, like `ros2 bag info`.

Prints the files, size, duration, start and end, message count and, per topic, type,
count and serialization format. Counts come from the MCAP files themselves (their summary,
or a scan of a file without one); when they differ from metadata.yaml, or a file has no
summary (its writer was killed), that is said. ``--json`` prints the same as one object.
Exit code 0, 2 when BAG is not a bag.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "info", help="topics, types, counts and duration of a bag (like ros2 bag info)",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", metavar="BAG", help="bag directory (or one .mcap file)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=info)


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024.0
    return f"{n} B"


def _when(ns: int) -> str:
    t = _dt.datetime.fromtimestamp(ns / 1e9)
    return f"{t:%b %d %Y %H:%M:%S}.{int(ns % 10**9):09d} ({ns / 1e9:.9f})"


def describe(path: str) -> dict:
    from ..bag.reader import Bag
    bag = Bag(path)
    topics = bag.topics()
    start, end = bag.time_range()
    meta = bag.metadata or {}
    meta_counts = {t["topic_metadata"]["name"]: t["message_count"]
                   for t in meta.get("topics_with_message_count", []) or []}
    mismatch = {name: {"files": t.count, "metadata.yaml": meta_counts.get(name)}
                for name, t in topics.items()
                if meta and meta_counts.get(name) != t.count}
    return {
        "bag": os.path.abspath(path),
        "files": [os.path.basename(f) for f in bag.files],
        "size_bytes": sum(os.path.getsize(f) for f in bag.files),
        "storage_identifier": meta.get("storage_identifier", "mcap"),
        "metadata_version": meta.get("version"),
        "ros_distro": meta.get("ros_distro"),
        "status": (meta.get("custom_data") or {}).get("caster_bench.status"),
        "start_ns": start, "end_ns": end, "duration_s": (end - start) / 1e9,
        "message_count": sum(t.count for t in topics.values()),
        "topics": [{"name": t.name, "type": t.type, "count": t.count,
                    "serialization_format": "cdr"} for t in topics.values()],
        "incomplete_files": {os.path.basename(k): v for k, v in bag.incomplete.items()},
        "count_mismatch": mismatch,
        "custom_data": meta.get("custom_data") or {},
    }


def info(args) -> int:
    from ..bag.metadata import MetadataError
    try:
        d = describe(args.bag)
    except (FileNotFoundError, MetadataError, NotADirectoryError) as exc:
        print(f"caster-bench info: error: {exc}", flush=True)
        return 2
    if args.json:
        print(json.dumps(d, indent=2, sort_keys=False))
        return 0
    width = max([len(t["name"]) for t in d["topics"]] + [10])
    lines = [
        f"Files:             {', '.join(d['files'])}",
        f"Bag size:          {_size(d['size_bytes'])}",
        f"Storage id:        {d['storage_identifier']}",
        f"ROS Distro:        {d['ros_distro'] or 'unknown'}",
        f"Duration:          {d['duration_s']:.9f}s",
    ]
    if d["message_count"]:
        lines += [f"Start:             {_when(d['start_ns'])}",
                  f"End:               {_when(d['end_ns'])}"]
    lines.append(f"Messages:          {d['message_count']}")
    for i, t in enumerate(d["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']} | "
                     f"Count: {t['count']} | Serialization Format: cdr")
    if d["status"]:
        lines.append(f"Recording status:  {d['status']}")
    loss = d["custom_data"].get("caster_bench.imu_missing")
    seq = d["custom_data"].get("caster_bench.lost_by_sequence")
    if loss is not None or seq is not None:
        lines.append(f"Recorder losses:   {loss or 0} Imu samples (stamp gaps), "
                     f"{seq or 0} messages (sequence gaps)")
    for f, why in d["incomplete_files"].items():
        lines.append(f"WARNING: {f} has no summary ({why}); run `caster-bench recover "
                     f"{d['bag']}`")
    for name, c in d["count_mismatch"].items():
        lines.append(f"WARNING: {name}: {c['files']} messages in the files, "
                     f"{c['metadata.yaml']} in metadata.yaml")
    print("\n".join(lines), flush=True)
    return 0
