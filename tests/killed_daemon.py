"""`mousepose run` in a subprocess, killed with SIGKILL once it has got somewhere."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable


def run_then_sigkill(out: Path, url: str, ready: Callable[[], bool], delay_s: float = 0.0) -> int:
    """Start the daemon writing to ``out``, wait (bounded, ~60 s) until ``ready()``, then
    ``delay_s`` more, and SIGKILL it; returns its exit code."""
    proc = subprocess.Popen([sys.executable, "-m", "mousepose", "run", "--port", url, "--rig",
                             "paper3", "--out", str(out), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for _ in range(600):
            if ready():
                break
            time.sleep(0.1)
        time.sleep(delay_s)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode
