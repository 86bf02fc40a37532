"""`mousepose conformance --port URL [--json] [--only S4]`: a device against protocol/spec.md."""

from __future__ import annotations

import argparse
import json
import math

from ..device.conformance import CHECKS, Verdict, run_checks
from ..errors import UserError
from ..device.link import DEFAULT_BAUD, DeviceLink, open_port


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "conformance", help="check a device against the protocol spec, clause by clause",
        description="Run every device check of protocol/spec.md against a live device (a tty or "
                    "any pySerial URL, e.g. the virtual rig's sim://). Exit 0 only when every "
                    "applicable clause passes.")
    p.add_argument("--port", required=True)
    p.add_argument("--baud", type=int, default=DEFAULT_BAUD)
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.add_argument("--only", action="append", metavar="CLAUSE",
                   help="only clauses starting with this id, e.g. S8 or S6.1.1 (repeatable)")
    p.add_argument("--seconds", type=float, default=1.0, help="how long stream checks watch")
    p.set_defaults(func=run)


def _check_args(args: argparse.Namespace) -> None:
    """Refuse what would check nothing, before the port is opened."""
    if not (math.isfinite(args.seconds) and args.seconds > 0):
        raise UserError(f"--seconds {args.seconds:g}: want a positive number of seconds")
    for prefix in args.only or ():
        if not any(c.clause.startswith(prefix) for c in CHECKS):
            raise UserError(f"--only {prefix}: no clause starts with it "
                            f"(known: {', '.join(sorted({c.clause for c in CHECKS}))})")


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    port = open_port(args.port, args.baud)
    try:
        results = run_checks(DeviceLink(port), args.only, args.seconds)
    finally:
        port.close()
    failed = sum(r.verdict is Verdict.FAIL for r in results)
    if args.json:
        print(json.dumps({"port": args.port, "passed": failed == 0,
                          "results": [r.to_json() for r in results]}, indent=1))
    else:
        for r in results:
            print(r.line())
        counts = {v: sum(r.verdict is v for r in results) for v in Verdict}
        print(f"{counts[Verdict.PASS]} passed, {counts[Verdict.FAIL]} failed, "
              f"{counts[Verdict.NA]} not applicable")
    return 1 if failed or not results else 0
