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


def test_fatigue_benchmark_quick(capsys, tmp_path):
    from benchmarks.bench_fatigue import main as fatigue_main

    out_json = tmp_path / "f.json"
    assert fatigue_main(["--quick", "--out", str(out_json)]) == 0
    out = capsys.readouterr().out
    assert "F1 10 s FES, fatigue on" in out and "P2 voluntary simulate() only" in out
    import json

    res = json.loads(out_json.read_text())
    for key in ("F1_on_off", "P2_on_off", "P2_simulate_on_off"):
        assert res[key]["ratio_wall"] > 0 and res[key]["on_cpu_s"] > 0
