"""The ``mousepose`` command: parse arguments, dispatch to ``mousepose.commands.<name>``.

Each command module exposes ``add_parser(subparsers)`` (which sets ``func`` via
``set_defaults``) and keeps its work in the package's core modules.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys

from . import __version__
from .errors import UserError
from .validate import Parser

# Subcommand modules under mousepose.commands, in the order `--help` lists them.
COMMANDS = [
    "decode",
    "simulate",
    "replay",
    "eval",
    "calibrate",
    "urdf",
    "run",
    "doctor",
    "rig",
    "bag",
    "conformance",
    "flash",
]


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="mousepose",
        description="Pose sensor from N synchronised optical mice: decode, replay, evaluate, run.",
    )
    parser.add_argument("--version", action="version", version=f"mousepose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"mousepose.commands.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:    # --help, --version, or a bad argument (one line, exit 2)
        return 0 if exc.code is None else int(exc.code)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"mousepose {args.command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `mousepose decode big.bin | head`: the reader went away; not an error of ours.
        sys.stderr.close()
        return 0
    except OSError as exc:
        if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO):
            raise
        # a full disk under stdout (or a file a command streams to): one line, no traceback
        print(f"mousepose {args.command}: cannot write: {exc.strerror}", file=sys.stderr)
        _drop_stdout()
        return 1


def _drop_stdout() -> None:
    """Discard what stdout still buffers, so the interpreter's exit flush cannot fail again."""
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
