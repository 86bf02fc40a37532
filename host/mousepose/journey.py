"""The README's journey ("From parts to a calibrated rig") as it is written: its virtual-rig
lines extracted from README.md, run in order in one folder, and checked against the true rig
the virtual robot is built as (``paper3_true``). ``./tools/demo journey`` and
tests/test_journey.py both run it, so the README's lines are the ones that are tested.

Each step of the section shows the device form (a ``console`` block, ``$ mousepose ...
--port /dev/ttyACM0``) and right after it the virtual rig's form (an ``sh`` block): the same
line with the exact ``sim://`` URL as the port (and ``--no-reconnect``, which ends ``run`` when
the URL's ``end=close`` device goes away, where a user presses Ctrl-C). ``drift`` says where a
virtual-rig line is not its device line with the port swapped.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SECTION = "## From parts to a calibrated rig"
DEVICE_PORT = "/dev/ttyACM0"
TRUE_RIG = "paper3_true"
README = Path(__file__).resolve().parents[2] / "README.md"
# what the journey must find (the README's figures are well inside)
RIG_NEW_DEG = 0.5
CAL_SCALE, CAL_DEG, CAL_MM = 0.002, 0.2, 1.0
ATE_RATIO = 1.25


@dataclass
class Line:
    text: str            # the virtual rig's command line, as in the README
    paired: bool         # its block follows a device (console) block: it has a device twin


@dataclass
class Result:
    line: str
    rc: int
    out: str
    err: str


def section(readme: str) -> str:
    start = readme.index(SECTION)
    end = readme.find("\n## ", start + len(SECTION))
    return readme[start:end if end >= 0 else None]


def _blocks(text: str) -> list[tuple[str, list[str]]]:
    """(language, lines) of each fenced block, in order (indentation removed)."""
    out, lang, body = [], None, []
    for raw in text.splitlines():
        line = raw.strip()
        if lang is None and line.startswith("```"):
            lang, body = line[3:].strip(), []
        elif lang is not None and line == "```":
            out.append((lang, body))
            lang = None
        elif lang is not None:
            body.append(line)
    return out


def lines(readme: str) -> tuple[list[Line], list[str]]:
    """The virtual rig's command lines (in order) and the device lines (``$ `` dropped)."""
    blocks = _blocks(section(readme))
    sim, device = [], []
    for k, (lang, body) in enumerate(blocks):
        if lang == "console":
            device += [ln[2:] for ln in body if ln.startswith("$ mousepose ")]
        elif lang == "sh":
            paired = k > 0 and blocks[k - 1][0] == "console"
            sim += [Line(ln, paired) for ln in body if ln.startswith("mousepose ")]
    return sim, device


def as_device(line: str) -> str:
    """The line with its port a device's and without ``--no-reconnect``."""
    args = shlex.split(line)
    if "--port" in args:
        args[args.index("--port") + 1] = DEVICE_PORT
    args = [a for a in args if a != "--no-reconnect"]
    return " ".join(shlex.quote(a) if " " in a else a for a in args)


def drift(readme: str) -> list[str]:
    """Each paired virtual-rig line that is not one of its step's device lines with the port
    swapped (empty: none)."""
    sim, device = lines(readme)
    plain = {" ".join(shlex.quote(a) if " " in a else a for a in shlex.split(d)) for d in device}
    return [s.text for s in sim if s.paired and as_device(s.text) not in plain]


@contextlib.contextmanager
def _cwd(path: Path):
    old = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


def run_line(line: str, workdir: Path) -> Result:
    """One README line through the real CLI, in-process, in ``workdir``."""
    from .cli import main

    out, err = io.StringIO(), io.StringIO()
    with _cwd(workdir), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(shlex.split(line)[1:])
        except SystemExit as exc:   # argparse
            rc = exc.code if isinstance(exc.code, int) else 2
    return Result(line, rc, out.getvalue(), err.getvalue())


def run(workdir: Path, readme: str | None = None, echo=None) -> list[Result]:
    """Every virtual-rig line of the journey, in order, in ``workdir``; ``echo(result)`` after
    each. Stops at the first failing line (the later ones need its files)."""
    text = README.read_text() if readme is None else readme
    results = []
    for line in lines(text)[0]:
        r = run_line(line.text, workdir)
        results.append(r)
        if echo:
            echo(r)
        if r.rc != 0:
            break
    return results


def ate_mm(eval_out: str) -> float:
    m = re.search(r"ATE\s+([\d.]+) mm", eval_out)
    if not m:
        raise ValueError(f"no ATE in eval's output: {eval_out!r}")
    return float(m.group(1))


def rig_errors(rig, true) -> tuple[float, float, float]:
    """Largest |scale ratio - 1|, angle error (deg) and position error (mm) over the sensors."""
    from .pose.se2 import wrap_angle

    return (float(np.max(np.abs(rig.scale / true.scale - 1))),
            float(np.max(np.degrees(np.abs(wrap_angle(rig.angles_rad - true.angles_rad))))),
            float(np.max(np.linalg.norm(rig.positions_mm - true.positions_mm, axis=1))))


def check(workdir: Path, results: list[Result]) -> tuple[list[str], list[str]]:
    """(failures, figures) of a journey run in ``workdir``: every line exits 0; `rig new`
    finds every mount and mirror; both calibrations land on the true rig; the calibrated rig
    tracks the fresh trajectory about as well as the true one."""
    from .io.rigfile import load_rig

    bad = [f"exit {r.rc}: {r.line}\n{r.err.strip()}" for r in results if r.rc != 0]
    if bad or len(results) != len(lines(README.read_text())[0]):
        return bad or ["the journey stopped early"], []
    true = load_rig(TRUE_RIG)
    figures = []
    new = load_rig(workdir / "rig.toml")
    if list(new.flip_y) != list(true.flip_y) or rig_errors(new, true)[1] > RIG_NEW_DEG:
        bad.append(f"rig new: mounts off the true rig by more than {RIG_NEW_DEG} deg or mirrored wrongly")
    for name in ("cal", "guided"):
        s, d, mm = rig_errors(load_rig(workdir / f"{name}.toml"), true)
        figures.append(f"{name}.toml: within {100 * s:.3f} % scale, {d:.3f} deg, {mm:.3f} mm of {TRUE_RIG}")
        if s > CAL_SCALE or d > CAL_DEG or mm > CAL_MM:
            bad.append(f"{name}.toml is off {TRUE_RIG}: {100 * s:.3f} %, {d:.3f} deg, {mm:.3f} mm")
    evals = [r for r in results if r.line.startswith("mousepose eval ")]
    ate = {shlex.split(r.line)[2]: ate_mm(r.out) for r in evals}
    figures.append("fresh inverted L: ATE " + ", ".join(f"{k} {v:.2f} mm" for k, v in ate.items()))
    if ate["fresh-cal.tum"] > ATE_RATIO * ate["fresh-true.tum"]:
        bad.append(f"the calibrated rig's ATE is above {ATE_RATIO} x the true rig's: {ate}")
    return bad, figures


def main(argv: list[str] | None = None) -> int:
    """`./tools/demo journey [DIR]`: the README's journey on the virtual rig, then the check."""
    args = sys.argv[1:] if argv is None else argv
    workdir = Path(args[0] if args else README.parent / "out" / "journey")
    if workdir.exists() and any(workdir.iterdir()):
        print(f"journey: {workdir} is not empty: give a new folder", file=sys.stderr)
        return 2
    workdir.mkdir(parents=True, exist_ok=True)
    stale = drift(README.read_text())
    if stale:
        print("journey: README lines whose device form is not shown beside them:\n  " +
              "\n  ".join(stale), file=sys.stderr)
        return 1

    def echo(r: Result) -> None:
        print(f"$ {r.line}\n{r.out}{r.err}", end="" if (r.out + r.err).endswith("\n") else "\n",
              flush=True)

    print(f"journey: the README's lines on the virtual rig, in {workdir}\n", flush=True)
    bad, figures = check(workdir, run(workdir, echo=echo))
    for f in figures:
        print(f"journey: {f}")
    for b in bad:
        print(f"journey: FAIL: {b}", file=sys.stderr)
    print("journey: ok" if not bad else "journey: FAIL", flush=True)
    return 0 if not bad else 1
