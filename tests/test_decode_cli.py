"""`mousepose decode`: JSON lines out, exit 0 on garbage, one clear line for a missing file."""

import json
import subprocess
import sys

from conftest import load_vectors


def _run(*args, stdin=b""):
    return subprocess.run([sys.executable, "-m", "mousepose", "decode", *args], input=stdin,
                          capture_output=True, timeout=60)


def test_decodes_vectors_file_to_json_lines(tmp_path):
    vectors = load_vectors()["vectors"]
    capture = tmp_path / "capture.bin"
    capture.write_bytes(b"".join(bytes.fromhex(v["wire"]) for v in vectors if "body" in v))

    proc = _run(str(capture))

    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(x) for x in proc.stdout.decode().splitlines()]
    frames, counters = lines[:-1], lines[-1]["counters"]
    assert [f["type"] for f in frames] == [v["events"][0]["type"] for v in vectors if "body" in v]
    assert counters["frames_ok"] == len(frames)
    assert counters["bytes_discarded"] == 0


def test_garbage_on_stdin_is_data_not_an_error():
    proc = _run("-", stdin=bytes(range(256)) * 8)

    assert proc.returncode == 0
    counters = json.loads(proc.stdout.decode().splitlines()[-1])["counters"]
    assert counters["frames_ok"] == 0 and counters["bytes_in"] == 2048
    assert not proc.stderr


def test_missing_file_gives_one_line_and_nonzero_exit(tmp_path):
    proc = _run(str(tmp_path / "nope.bin"))

    assert proc.returncode == 2
    assert proc.stderr.decode().strip().splitlines() == [
        f"mousepose decode: no such file: {tmp_path / 'nope.bin'}"]
    assert not proc.stdout


def test_bad_arguments_exit_nonzero_without_traceback():
    proc = _run()

    assert proc.returncode == 2
    assert b"Traceback" not in proc.stderr


def test_a_sample_of_another_n_is_shown_flagged_and_counted(tmp_path):
    # S6.1.5 (1.4, review 11's M2): the vector sample_of_another_n_skipped, as the command
    # shows it: the n = 1 SAMPLE flagged other_n, the next one 0 lost, the counters say so
    vector = next(v for v in load_vectors()["vectors"] if v["name"] == "sample_of_another_n_skipped")
    capture = tmp_path / "capture.bin"
    capture.write_bytes(bytes.fromhex(vector["wire"]))

    proc = _run(str(capture))

    lines = [json.loads(x) for x in proc.stdout.decode().splitlines()]
    frames, counters = lines[:-1], lines[-1]["counters"]
    assert [f.get("other_n", False) for f in frames] == [False, False, True, False]
    assert [f["lost_before"] for f in frames] == [0, 0, 0, 0]
    assert counters["other_n"] == 1 and counters["frames_lost"] == 0
    assert counters["out_of_order"] == counters["restarts"] == 0
