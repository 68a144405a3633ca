"""Running the studies: one (:func:`run_study`) or every one with its index (:func:`run_all`)."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from ..io.atomic import atomic_write_text
from . import STUDY_NAMES, study_module
from ._common import jsonable, out_folder


def run_study(name: str, out_dir: str | os.PathLike) -> dict:
    """Run study ``name``; figures and ``summary.json`` go to ``out_dir/<name>/``. Returns the summary."""
    mod = study_module(name)
    return mod.run(out_folder(Path(out_dir) / name))


def run_all(out_dir: str | os.PathLike, names=STUDY_NAMES) -> dict:
    """Run every study (in :data:`STUDY_NAMES` order) and write ``out_dir/summary.json``.

    The index records each study's wall time (s), folder and paper findings (the fatigue study:
    ``paper_findings`` empty, its checks under ``fatigue_findings``). A study that raises
    is recorded with its error and the others still run; a RuntimeError naming the failed
    studies is raised at the end, after the index is written.
    """
    for n in names:
        study_module(n)  # fail fast on a bad name, before any long run
    out = out_folder(out_dir)
    index: dict = {"studies": {}, "failed": []}
    t_all = time.perf_counter()
    for n in names:
        t0 = time.perf_counter()
        try:
            s = run_study(n, out)
            index["studies"][n] = {"wall_time_s": time.perf_counter() - t0, "folder": n,
                                   "paper_findings": s.get("paper_findings", {})}
            if "fatigue_findings" in s:   # not the paper's: kept apart from its findings
                index["studies"][n]["fatigue_findings"] = s["fatigue_findings"]
        except Exception as exc:  # noqa: BLE001 - recorded, then re-raised below
            index["studies"][n] = {"wall_time_s": time.perf_counter() - t0, "folder": n,
                                   "error": f"{type(exc).__name__}: {exc}"}
            index["failed"].append(n)
    index["total_wall_time_s"] = time.perf_counter() - t_all
    clean = jsonable(index)
    atomic_write_text(out / "summary.json", json.dumps(clean, indent=2, allow_nan=False) + "\n")
    if index["failed"]:
        raise RuntimeError(f"studies failed: {', '.join(index['failed'])} (see {out / 'summary.json'})")
    return clean
