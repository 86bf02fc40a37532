"""`mousepose conformance --port URL [--json] [--only S8]`: a device against protocol/spec.md."""

from __future__ import annotations

import argparse
import json
import urllib.parse

from ..device.conformance import CHECKS, COVERED_ELSEWHERE, Verdict, run_checks, selected
from ..errors import UserError
from ..validate import BAUD, Number
from ..device.link import DEFAULT_BAUD, DeviceLink, open_port


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "conformance", help="check a device against the protocol spec, clause by clause",
        description="Run every device check of protocol/spec.md against a live device (a tty or "
                    "any pySerial URL, e.g. the virtual rig's sim://). Answers are matched by "
                    "tag, windows are in device time (t_us); the link's round trip is measured "
                    "and reported. Exit 0 only when no check fails.")
    p.add_argument("--port", required=True)
    p.add_argument("--baud", type=BAUD, default=DEFAULT_BAUD)
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.add_argument("--only", action="append", metavar="ID",
                   help="only checks whose id starts with this, e.g. S8, S6.1.1 or "
                        "S3.3.bad_crc (repeatable)")
    p.add_argument("--seconds", type=Number("seconds of device time", 0, 3600, lo_open=True), default=2.0,
                   help="how long the stream checks watch, in device time (default 2)")
    p.add_argument("--link-latency-ms", type=Number("ms", 0, 60_000), default=0.0,
                   help="one-way latency of the link if known (a radio, a slow bridge): twice "
                        "it widens the answer bound; the measured PING round trip widens it by at "
                        "most 100 ms (it holds the device's own answer time), so declare a slower "
                        "link")
    p.add_argument("--noisy-link", action="store_true",
                   help="the link can damage bytes although its URL names a socket (a TCP "
                        "bridge to a UART, e.g. ser2net or a Wi-Fi serial bridge): a damaged "
                        "frame is then no proof against the device (S3.2.crc)")
    p.add_argument("--no-host-clock", action="store_true",
                   help="skip S7.4.clock (device clock vs this host's): for a device paced by "
                        "this host, e.g. the virtual rig on a loaded machine")
    p.set_defaults(func=run)


def _check_args(args: argparse.Namespace) -> None:
    """Refuse what would check nothing, before the port is opened."""
    for prefix in args.only or ():
        if not any(selected(c.id, [prefix]) for c in CHECKS):
            raise UserError(f"--only {prefix}: no check id starts with it "
                            f"(known: {', '.join(c.id for c in CHECKS)})")


def byte_exact(url: str) -> bool:
    """Whether a port URL names a link that cannot damage bytes (S3.2.crc, 1.4): a TCP socket
    (``socket://``; ``--noisy-link`` when it bridges a UART), a loopback (``loop://``), a
    pseudo-terminal (``/dev/pts/N``) or the virtual rig without line noise (``sim://`` with no
    ``flip``/``drop``). A USB-serial line can damage bytes, and so can ``rfc2217://`` (review
    123's H3: by definition a serial line behind a network port)."""
    parsed = urllib.parse.urlsplit(url)
    if parsed.scheme in ("socket", "loop"):
        return True
    if parsed.scheme == "sim":
        query = urllib.parse.parse_qs(parsed.query)
        return not any(float(v or 0) > 0 for k in ("flip", "drop") for v in query.get(k, []))
    return url.startswith("/dev/pts/")


def run(args: argparse.Namespace) -> int:
    _check_args(args)
    port = open_port(args.port, args.baud)
    try:
        report = run_checks(DeviceLink(port), args.only, args.seconds, args.link_latency_ms,
                            host_clock=not args.no_host_clock,
                            byte_exact=byte_exact(args.port) and not args.noisy_link)
    finally:
        port.close()
    results = report.results
    if args.json:
        print(json.dumps({"port": args.port, "passed": report.failed == 0,
                          "link": report.link.to_json(),
                          "results": [r.to_json() for r in results],
                          "not_checkable": report.not_checkable,
                          "covered_elsewhere": COVERED_ELSEWHERE}, indent=1))
    else:
        print(f"link: {report.link.summary()}")
        for r in results:
            print(r.line())
        counts = {v: sum(r.verdict is v for r in results) for v in Verdict}
        print(f"{counts[Verdict.PASS]} passed, {counts[Verdict.FAIL]} failed, "
              f"{counts[Verdict.INCONCLUSIVE]} inconclusive, {counts[Verdict.NA]} not applicable; "
              f"{len(report.not_checkable)} clauses not checkable from the link (--json lists "
              "them with the reason)")
    return 1 if report.failed or not results else 0
