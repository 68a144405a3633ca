"""Issue 17: the paper's findings under its alternative readings (examples/studies/paper_readings.toml).

    python -m benchmarks.paper_readings [STUDY.toml] [-o OUT] [--only NAME ...] [--workers N]

Each reading is a set of parameter overrides applied to the named presets (the studies load their
presets through ``load_preset``; here it is wrapped so that the overrides are merged in, nothing
else changes). Every study listed is rerun per reading into ``OUT/<reading>/``; ``OUT/readings.json``
holds, per reading, every finding (True/False), the held count, and the guards:

* fes-protocol: the eight plateaus rise with intensity (its ``paper_findings``);
* the table values: each study's ``parameters`` record equals the preset's table value except the
  reading's own overrides (checked: no other key changed).

The decomposed-data guards (TA_35_D, GM_30 correlations) use the ``tibialis_caillet`` preset, which no
reading here touches, so they are unchanged by construction (docs/paper-fidelity.md).
One process per reading (the wrap is per process), ``--workers`` at a time (default 1).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_STUDY = ROOT / "examples" / "studies" / "paper_readings.toml"


def _run_reading(name: str, overrides: dict, presets: list, studies: list, out: str) -> dict:
    from neuromech import parameters
    from neuromech import studies as st

    orig = parameters.load_preset

    def wrapped(preset, extra=None):
        p = orig(preset, extra)
        return p.override(overrides) if (preset in presets and overrides) else p

    t0 = time.perf_counter()
    res = {"overrides": overrides, "studies": {}, "findings": {}}
    for s in studies:
        mod = st.study_module(s)
        mod.load_preset = wrapped          # the study modules import load_preset by name
        t1 = time.perf_counter()
        summ = st.run_study(s, Path(out) / name)
        res["studies"][s] = {"wall_time_s": time.perf_counter() - t1,
                             "n_findings": len(summ.get("paper_findings", {}))}
        for k, v in summ.get("paper_findings", {}).items():
            res["findings"][f"{s}:{k}"] = bool(v)
        # guard: table values -- only the reading's keys differ from the preset
        rec = summ.get("parameters", {})
        if "values" in rec and rec.get("preset") in presets:
            base = orig(rec["preset"]).flat()
            changed = sorted(k for k, v in rec["values"].items() if base.get(k) != v)
            res["studies"][s]["changed_keys"] = changed
    res["held"] = sum(res["findings"].values())
    res["total"] = len(res["findings"])
    res["wall_time_s"] = time.perf_counter() - t0
    return res


def markdown_table(allres: dict) -> str:
    """The findings x readings table (1 = holds), one row a finding, the held counts last."""
    names = list(allres)
    keys = list(allres[names[0]]["findings"])
    short = {n: f"R{j}" for j, n in enumerate(names)}
    lines = ["| finding | " + " | ".join(short[n] for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for k in keys:
        lines.append(f"| `{k}` | " + " | ".join(
            ("1" if allres[n]["findings"].get(k) else "0") for n in names) + " |")
    lines.append("| **held** | " + " | ".join(f"**{allres[n]['held']}**" for n in names) + " |")
    legend = "\n".join(f"* {short[n]}: `{n}`" for n in names)
    return legend + "\n\n" + "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="?", default=str(DEFAULT_STUDY))
    ap.add_argument("-o", "--out", default="out/paper_readings")
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--table", action="store_true", help="print OUT/readings.json as a markdown table, run nothing")
    a = ap.parse_args(argv)
    if a.table:
        print(markdown_table(json.loads((Path(a.out) / "readings.json").read_text())))
        return 0
    cfg = tomllib.loads(Path(a.study).read_text())
    readings = cfg["readings"]
    names = a.only or list(readings)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "readings.json"
    allres = json.loads(path.read_text()) if path.exists() else {}
    with ProcessPoolExecutor(a.workers) as ex:
        futs = {n: ex.submit(_run_reading, n, readings[n].get("overrides", {}),
                             readings[n].get("presets", cfg["presets"]), cfg["studies"], str(out))
                for n in names}
        for n, f in futs.items():
            allres[n] = f.result()
            path.write_text(json.dumps(allres, indent=1) + "\n")
            r = allres[n]
            print(f"{n:36s} held {r['held']}/{r['total']}  ({r['wall_time_s']:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
