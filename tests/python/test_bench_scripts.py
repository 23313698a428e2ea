"""The measurement scripts under benches/ that take arguments: bad input exits
with status 2 and a usage line (docs/performance.md)."""

import os
import subprocess
import sys

import pytest

BENCHES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "benches")


def run(script, *args):
    return subprocess.run(
        [sys.executable, os.path.join(BENCHES, script), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize(
    "args",
    [[], ["1", "2"], ["5", "2", "1"], ["1", "0", "1"], ["x", "10", "1"], ["1", "10", "-1"], ["1", "10", "1", "4"]],
)
def test_busy_rejects_bad_arguments(args):
    r = run("busy.py", *args)
    assert r.returncode == 2
    assert "usage: busy.py ON_MS PERIOD_MS SECONDS" in r.stderr


def test_busy_runs_for_its_duration():
    r = run("busy.py", "1", "10", "0.05")
    assert r.returncode == 0, r.stderr


def test_compare_results_rejects_a_missing_file(tmp_path):
    missing = str(tmp_path / "none.csv")
    r = run("compare_results.py", missing, missing)
    assert r.returncode == 2
    assert f"cannot read {missing}" in r.stderr
