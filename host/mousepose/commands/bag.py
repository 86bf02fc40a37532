"""``mousepose bag info|recover DIR``: what a rosbag2 of `mousepose run` holds (read by
streaming, a file cut by a crash included), and making a cut one whole again."""

from __future__ import annotations

import argparse

from ..errors import UserError
from ..ros2.bag import read_bag, recover_bag


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="rosbag2 tools: what a bag holds, recover a bag cut by a crash",
                       description="Tools for the bags `mousepose run --bag` writes: a directory "
                                   "of MCAP files DIR_0.mcap, DIR_1.mcap, ... of 30 s each.")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    i = actions.add_parser(
        "info", help="files, topics and message counts, read by streaming (a cut file too)",
        description="Every file is read front to back, so a file cut by a crash (no footer) "
                    "counts as far as its records are whole; no recovery is needed to read it.")
    i.add_argument("dir", metavar="DIR", help="the bag directory (e.g. OUT/bag)")
    i.set_defaults(func=info)
    r = actions.add_parser(
        "recover", help="rewrite a cut bag's last file whole, for seeking readers",
        description="A bag whose writer was killed holds every record up to the last flush "
                    "(0.1 s before the cut) in its last file, which has no MCAP summary or "
                    "footer (`bag info` and `eval --bag` read it as it is). This rewrites that "
                    "file from its complete records, indexed and closed, and metadata.yaml, so "
                    "every MCAP reader opens it. It needs free space for a copy of that file "
                    "(at most 30 s of messages); without it nothing is changed. An intact bag is "
                    "left unchanged.")
    r.add_argument("dir", metavar="DIR", help="the bag directory (e.g. OUT/bag)")
    r.set_defaults(func=run)


def info(args: argparse.Namespace) -> int:
    try:
        scans = read_bag(args.dir)
    except (ValueError, OSError) as exc:
        raise UserError(f"{args.dir}: {getattr(exc, 'strerror', None) or exc}") from None
    topics: dict[tuple[str, str], int] = {}
    t = [log for s in scans for _, log, _, _ in s.messages]
    for s in scans:
        state = "whole" if s.complete else f"cut at byte {s.good_end} of {s.size} (read as far as whole)"
        print(f"{s.path.name}: {len(s.messages)} messages, {state}")
        for cid, *_ in s.messages:
            key = s.channels[cid]
            topics[key] = topics.get(key, 0) + 1
    for (topic, msgtype), n in sorted(topics.items()):
        print(f"  {topic} ({msgtype}): {n}")
    span = (max(t) - min(t)) * 1e-9 if t else 0.0
    print(f"{sum(topics.values())} messages over {span:.3f} s of stamps in {len(scans)} files")
    return 0


def run(args: argparse.Namespace) -> int:
    try:
        got = recover_bag(args.dir)
    except (ValueError, OSError) as exc:
        raise UserError(f"{args.dir}: {getattr(exc, 'strerror', None) or exc}") from None
    if got.was_intact:
        print(f"{args.dir}: intact, {got.messages} messages; nothing to do")
    else:
        print(f"{args.dir}: recovered {got.messages} messages ({got.bytes_cut} bytes of a cut "
              f"chunk dropped; rewrote {', '.join(got.files) or 'metadata.yaml'})")
    return 0
