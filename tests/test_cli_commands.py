"""The `gprtwin` subcommands that hand their arguments to a module (process, plan, coverage, bench, ...)."""

from __future__ import annotations

import json
import subprocess
import sys


def _gprtwin(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "scenarios.cli", *args], capture_output=True, text=True,
                          timeout=120)


def test_every_make_target_has_a_subcommand_with_help():
    out = _gprtwin("--help").stdout
    for name in ("validate", "scenario", "campaign", "process", "plan", "coverage", "realism", "bench", "regress",
                 "paper"):
        assert name in out
    assert "--dataset" in _gprtwin("process", "--help").stdout  # --help reaches the module's own parser


def test_coverage_arguments_pass_through_in_order():
    p = _gprtwin("coverage", "--scheme", "U-20", "--area", "0.8x0.8", "--step", "0.02", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["scheme"] == "U-20" and out["sweeps"] == 7  # seed 001 Table I


def test_process_missing_dataset_is_a_user_error(tmp_path):
    p = _gprtwin("process", "--dataset", str(tmp_path / "nope.h5"), "--out", str(tmp_path / "out"))
    assert p.returncode == 2
    assert "not found" in p.stderr and "Traceback" not in p.stderr
