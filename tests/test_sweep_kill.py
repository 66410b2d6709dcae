"""A sweep killed (SIGKILL, no chance to clean up) at a random moment, twice, then resumed: every grid
point exactly once, equal to an uninterrupted run, and no half row in the middle of a file."""
import csv
import io
import json
import os
import random
import signal
import subprocess
import sys
import time

from studies.jobs.sweep import parse_vary, run_sweep

VARY = "kt=2:7.5:48"            # three warm-start lines of 16 points, about 1.5 s on two workers
FIXED = "c=11.9"


def sweep_command(out):
    return [sys.executable, "-m", "studies.cli", "sweep", "hopper", "--vary", VARY, "--set", FIXED,
            "--out", str(out), "--quiet"]


def complete_rows(out) -> int:
    try:
        return (out / "results.csv").read_bytes().count(b"\n") - 1
    except FileNotFoundError:
        return 0


def kill_once_rows_exist(out, at_rows: int, extra_s: float) -> int:
    """Start the sweep, SIGKILL it (and its worker processes) once ``at_rows`` rows exist plus ``extra_s``,
    and not before this run has written a row of its own: a resumed run whose target the previous
    run had already passed was otherwise killed while still importing, before it recorded itself
    in metadata.json (CI, Dec 24 2026: 2 runs recorded instead of 3)."""
    target = max(at_rows, complete_rows(out) + 1)
    proc = subprocess.Popen(sweep_command(out), start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while complete_rows(out) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        time.sleep(extra_s)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stderr.close()
    return proc.returncode


def assert_no_half_rows_inside(out, fields: int):
    """Every line but possibly the last is whole: the writes append whole lines only."""
    text = (out / "results.csv").read_text()
    body = text.split("\n")[:-1]          # the part after the last newline may be a half line
    for row in csv.reader(io.StringIO("\n".join(body) + "\n")):
        assert len(row) == fields, row
    for line in (out / "spectra.jsonl").read_text().split("\n")[:-1]:
        json.loads(line)


def without_timing(row: dict) -> dict:
    return {k: v for k, v in row.items() if k != "elapsed_s"}


def test_a_sweep_killed_at_random_moments_resumes_to_the_uninterrupted_result(tmp_path):
    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    ref_dir = tmp_path / "uninterrupted"
    run_sweep("hopper", [parse_vary(VARY)], {"c": 11.9}, ref_dir, workers=1, progress=False)
    with open(ref_dir / "results.csv", newline="") as f:
        reference = {int(r["point"]): without_timing(r) for r in csv.DictReader(f)}
    ref_spectra = {json.loads(s)["point"]: s for s in (ref_dir / "spectra.jsonl").read_text().splitlines()}
    fields = len(next(iter(reference.values()))) + 1
    n = len(reference)

    out = tmp_path / "killed"
    kills = []
    for lo, hi in ((2, n // 3), (n // 3 + 2, 2 * n // 3)):
        at = rng.randint(lo, hi)
        code = kill_once_rows_exist(out, at, rng.uniform(0.0, 0.05))
        kills.append((at, complete_rows(out), code))
        assert code == -signal.SIGKILL, f"the sweep ended before it was killed (seed {seed}, kills {kills})"
        assert_no_half_rows_inside(out, fields)
    assert 0 < kills[0][1] < n, f"seed {seed}, kills {kills}"

    done = subprocess.run(sweep_command(out), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert f"{n} converged" in done.stderr and "reused from a previous run" in done.stderr
    with open(out / "results.csv", newline="") as f:
        table = list(csv.DictReader(f))
    points = [int(r["point"]) for r in table]
    assert sorted(points) == list(range(n)), f"seed {seed}, kills {kills}"      # each point exactly once
    assert {int(r["point"]): without_timing(r) for r in table} == reference, f"seed {seed}, kills {kills}"
    spectra = (out / "spectra.jsonl").read_text().splitlines()
    assert sorted(json.loads(s)["point"] for s in spectra) == list(range(n))
    assert {json.loads(s)["point"]: s for s in spectra} == ref_spectra
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["status"] == "complete" and len(meta["runs"]) == 3
    assert [r.get("status") for r in meta["runs"]] == [None, None, "complete"]   # the killed runs never finished
    # each resumed run reused exactly the rows committed when the previous one was killed
    assert [r["reused"] for r in meta["runs"]] == [0, kills[0][1], kills[1][1]], f"seed {seed}, kills {kills}"
