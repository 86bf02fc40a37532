"""The one validation layer for numbers from users: command-line options, URL parameters.

Every numeric option of every subcommand and every numeric ``sim://`` parameter declares its
domain here, once: the type (integer or not), finiteness (always), the range and the unit.
A value outside it is refused with one line that names the option, repeats the value and says
what is wanted, unit included::

    mousepose run: --duration nan: want a number > 0 and <= 604800 (seconds of device time)

The API, small on purpose:

``Number(unit, lo=None, hi=None, *, integer=False, lo_open=False, hi_open=False)``
    A domain. ``lo``/``hi`` are inclusive bounds (``lo_open``: ``> lo``). ``unit`` is the
    unit or what the number counts ("s", "mm", "frames", "TCP port"), shown in messages.
    - as an argparse ``type``: ``p.add_argument("--stale-ms", type=Number("ms", lo=0,
      lo_open=True, hi=60_000))``; a bad value is an argparse error (one line, exit 2);
    - ``.parse(text)`` -> the value, or ``ValueError("want ...")`` (URL parameters, ``K=V``);
    - ``.check(value)`` -> the value, or ``ValueError`` (a value already parsed: a rig
      file's, a default);
    - ``.accepts(text)`` -> bool (the tests' oracle);
    - ``.param(name, text)`` -> the value, or ``ValueError("NAME=TEXT: want ...")``.

``Parser``: the ``argparse.ArgumentParser`` of ``mousepose`` and its subcommands; its errors
are one line (``mousepose run: --cpi -5: want ...``) and exit 2, without the usage block
(``--help`` shows it).

Integers accept only integer text ("3", not "3.0" or "1e3"): a count written as a float is
more often a mistaken option than a wish for rounding. Bounds are chosen as the largest value
that still means something for the device or the program (a TCP port <= 65535, a duration
<= one week), never as a guess at what is "typical".
"""

from __future__ import annotations

import argparse
import math
import re
import sys

__all__ = ["Number", "Parser"]


class Number:
    """A numeric domain: integer or real, finite, within [lo, hi] (or open at either end)."""

    def __init__(self, unit: str = "", lo: float | None = None, hi: float | None = None, *,
                 integer: bool = False, lo_open: bool = False, hi_open: bool = False):
        self.unit, self.lo, self.hi = unit, lo, hi
        self.integer, self.lo_open, self.hi_open = integer, lo_open, hi_open
        # argparse names the type in some messages ("invalid Number value"): say what it is
        self.__name__ = "integer" if integer else "number"

    def describe(self) -> str:
        """'an integer in 1..65535 (TCP port)', 'a number > 0 and <= 1000 (Hz)'."""
        kind = "an integer" if self.integer else "a number"
        lo, hi = self.lo, self.hi
        if self.integer and lo is not None and hi is not None and not (self.lo_open or self.hi_open):
            rng = f" in {_g(lo)}..{_g(hi)}"
        else:
            parts = []
            if lo is not None:
                parts.append(f"{'>' if self.lo_open else '>='} {_g(lo)}")
            if hi is not None:
                parts.append(f"{'<' if self.hi_open else '<='} {_g(hi)}")
            rng = (" " + " and ".join(parts)) if parts else ""
        return f"{kind}{rng}" + (f" ({self.unit})" if self.unit else "")

    def check(self, value):
        """``value`` if it is in the domain, else ValueError('want ...')."""
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if ok and self.integer:
            ok = float(value).is_integer() if isinstance(value, float) else True
        if ok:
            ok = math.isfinite(value)
        if ok and self.lo is not None:
            ok = value > self.lo if self.lo_open else value >= self.lo
        if ok and self.hi is not None:
            ok = value < self.hi if self.hi_open else value <= self.hi
        if not ok:
            raise ValueError(f"want {self.describe()}")
        return int(value) if self.integer else float(value)

    def parse(self, text: str):
        """The value ``text`` spells, if in the domain; else ValueError('want ...')."""
        s = str(text).strip()
        try:
            value = int(s, 10) if self.integer else float(s)
        except ValueError:
            raise ValueError(f"want {self.describe()}") from None
        return self.check(value)

    def accepts(self, text: str) -> bool:
        try:
            self.parse(text)
        except ValueError:
            return False
        return True

    def param(self, name: str, text: str):
        """For ``NAME=VALUE`` parameters: ValueError('NAME=TEXT: want ...')."""
        try:
            return self.parse(text)
        except ValueError as exc:
            raise ValueError(f"{name}={text}: {exc}") from None

    def __call__(self, text: str):
        """argparse ``type=``: the message becomes 'OPTION TEXT: want ...' (``Parser``)."""
        try:
            return self.parse(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{text}: {exc}") from None

    def __repr__(self) -> str:
        return f"Number({self.describe()!r})"


def _g(x: float) -> str:
    return f"{x:g}" if isinstance(x, float) else str(x)


_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)
_ARGUMENT = re.compile(r"^argument ([^:]+): (.*)$", re.S)


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: 'mousepose run: --cpi -5: want an integer ...'.

    Subparsers made from it (``add_subparsers``) are ``Parser`` too (argparse's default
    ``parser_class`` is the parent's class)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # '-inf', '-1e3', '-nan' are values, as '-5' is (argparse knows only digits): then
        # '--duration -inf' is refused for its value, not as a missing one
        self._negative_number_matcher = _NEGATIVE

    def error(self, message: str):
        m = _ARGUMENT.match(message)
        if m:
            name, rest = m.group(1), m.group(2)
            # a Number's own message starts with the value: '--cpi -5: want ...'
            message = f"{name} {rest}" if ": want " in rest else f"{name}: {rest}"
        message = " ".join(message.split())
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")

    def exit(self, status=0, message=None):
        if message:
            sys.stderr.write(message)
        raise SystemExit(status)


# Domains more than one command uses (one definition each).
BAUD = Number("baud", 300, 12_000_000, integer=True)      # pySerial's and a USB bridge's span
SEED = Number("seed", 0, 2**32 - 1, integer=True)          # numpy's SeedSequence takes any, 32 bits say enough
WAIT_S = Number("seconds of device time", 0, 86_400, lo_open=True)   # how long to wait for a push
