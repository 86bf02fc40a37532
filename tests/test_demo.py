"""./tools/demo's main job, in fast mode: the whole chain runs and prints its ATE line."""

import re
import subprocess
import sys


def test_demo_runs_the_whole_chain_and_reports_ate(tmp_path):
    out = tmp_path / "demo"

    proc = subprocess.run([sys.executable, "-m", "mousepose.demo", "--speed", "fast", "--out",
                           str(out)], capture_output=True, text=True, timeout=300)

    assert proc.returncode == 0, proc.stderr[-2000:]
    ate = re.search(r"^ATE ([0-9.]+) mm$", proc.stdout, re.M)
    assert ate and float(ate.group(1)) < 5.0
    for name in ("capture.bin", "pose.tum", "gt.tum", "bag", "eval.png", "replay.png",
                 "sensors.csv"):
        assert (out / name).exists(), name
    assert "0 CRC errors" in proc.stdout
