"""``mousepose bag recover DIR``: make a rosbag2 cut by a crash (SIGKILL, power loss) readable."""

from __future__ import annotations

import argparse

from ..errors import UserError
from ..ros2.bag import recover_bag


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bag", help="rosbag2 tools: recover a bag cut by a crash",
                       description="Tools for the bags `mousepose run --bag` writes.")
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    actions.required = True
    r = actions.add_parser(
        "recover", help="keep every complete chunk of a cut bag and make it readable",
        description="A bag whose writer was killed holds its chunks up to the last flush (about "
                    "1 s before the cut) and no MCAP summary. This cuts the file back to its last "
                    "complete record, ends it with a footer readers accept, and rewrites "
                    "metadata.yaml. An intact bag is left unchanged.")
    r.add_argument("dir", metavar="DIR", help="the bag directory (e.g. OUT/bag)")
    r.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        got = recover_bag(args.dir)
    except (ValueError, OSError) as exc:
        raise UserError(f"{args.dir}: {exc}") from None
    if got.was_intact:
        print(f"{args.dir}: intact, {got.messages} messages; nothing to do")
    else:
        print(f"{args.dir}: recovered {got.messages} messages ({got.bytes_cut} bytes of a cut "
              "chunk dropped)")
    return 0
