"""Smoke test of the benchmark command (the full run lives in `python -m benchmarks`)."""
import pytest

from benchmarks.__main__ import main


def test_benchmark_quick(capsys):
    assert main(["--quick", "--skip-reproduce", "--repeat", "1"]) == 0
    out = capsys.readouterr().out
    assert "P1 FES protocol" in out and "P2 voluntary" in out
    for line in out.splitlines():
        if line.startswith(("P1", "P2")):
            fields = line.split()
            acc = float(fields[8] if line.startswith("P1") else fields[7])
            assert acc < 1e-3   # kernel against the per-unit fine-step reference
