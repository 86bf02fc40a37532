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


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The CLI's parser; with ``command`` (one of ``COMMANDS``) only that command's: building
    each command's imports its module (numpy, rosbags, construct...: 0.5 s), and a line that
    names its command needs no other (`mousepose flash` starts in 0.1 s). Anything else (no
    command, --help, --version, a typo) gets every command, to list or to refuse them."""
    parser = Parser(
        prog="mousepose",
        description="Pose sensor from N synchronised optical mice: decode, replay, evaluate, run.",
    )
    parser.add_argument("--version", action="version", version=f"mousepose {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in [command] if command in COMMANDS else COMMANDS:
        importlib.import_module(f"mousepose.commands.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv[0] if argv else None)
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
