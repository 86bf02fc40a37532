"""Print mousepose's ROS 2 topics as JSON lines, from a DDS participant of its own.

    python -m mousepose.ros2.echo --topic /odom --count 10 [--timeout 10] [--dds-network]

What a ROS 2 machine sees, without ROS: used by the tests as the "second process" subscriber
and handy for checking a running daemon. Loopback-only unless --dds-network.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from .dds import TOPICS, Ros2Subscriber


def _plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--topic", action="append", required=True,
                   help=f"a ROS topic: {', '.join(sorted(TOPICS))}, or a renamed one with --type")
    p.add_argument("--type", metavar="ROLE", choices=sorted(TOPICS),
                   help="the mousepose topic whose type the renamed --topic carries, e.g. /odom")
    p.add_argument("--count", type=int, default=10, help="stop after this many messages")
    p.add_argument("--timeout", type=float, default=10.0, help="stop after this many seconds")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or 0)")
    p.add_argument("--dds-network", action="store_true")
    args = p.parse_args(argv)
    kw = {} if args.domain_id is None else {"domain_id": args.domain_id}
    unknown = [t for t in args.topic if t not in TOPICS]
    if unknown and not args.type:
        p.error(f"{unknown[0]} is not one of {', '.join(sorted(TOPICS))}: say its type with --type")
    sub = Ros2Subscriber(args.topic, network=args.dds_network,
                         types={t: args.type for t in unknown}, **kw)
    print(json.dumps({"ready": True}), flush=True)
    got = 0
    deadline = time.monotonic() + args.timeout
    while got < args.count and time.monotonic() < deadline:
        for topic in args.topic:
            for msg in sub.take(topic):
                print(json.dumps({"topic": topic, "msg": _plain(msg)}), flush=True)
                got += 1
        time.sleep(0.005)
    return 0 if got >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
