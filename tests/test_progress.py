"""Progress lines of the long estimation commands (estimation.progress)."""
import io

import estimation.progress as pg


def test_silent_for_the_first_seconds_then_a_line_per_stage(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(pg.time, "perf_counter", lambda: clock[0])
    out = io.StringIO()
    p = pg.Progress("estimate-drive", stream=out)
    p.stage("building")
    p.step("iteration 1")
    assert out.getvalue() == ""                    # a short run stays quiet
    clock[0] = 2.5
    p.stage("solve")
    p.step("iteration 2")                          # same instant as the stage line: held back
    clock[0] = 2.9
    p.step("iteration 3")                          # < 1 s after the last line: held back
    clock[0] = 4.0
    p.step("iteration 4")
    lines = out.getvalue().splitlines()
    assert lines == ["neuromech: estimate-drive: solve [2.5 s]",
                     "neuromech: estimate-drive: solve: iteration 4 [4.0 s]"]


def test_quiet_prints_nothing(monkeypatch):
    clock = [10.0]
    monkeypatch.setattr(pg.time, "perf_counter", lambda: clock[0])
    out = io.StringIO()
    p = pg.Progress("calibrate-subject", enabled=False, stream=out)
    clock[0] = 100.0
    p.stage("grid")
    p.step("forward run 3")
    assert out.getvalue() == ""
