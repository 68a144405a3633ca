"""The numbers README.md quotes, from the commands that make them (issue 16, item 4a).

    python docs/make_numbers.py            # run the commands, print each number and README's value
    python docs/make_numbers.py --write    # ... and put the new values into README.md
    python docs/make_numbers.py --check    # exit 1 if a deterministic number of README differs

Each entry of :data:`NUMBERS` names a command (:data:`COMMANDS`: a README command, run in a
temporary folder from the repository root's view, or a benchmark), the regular expression that
reads the number from what the command prints (stderr or a JSON file), and the README text
around it (a regular expression whose group ``v`` is the number). ``timing`` numbers move with the
machine's load: ``--write`` updates them, ``--check`` does not compare them. Takes ~40 s on the
2-core machine (the commands themselves).
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EX = ROOT / "examples" / "configs"
DATA = ROOT.parent / "shared" / "data" / "decomposed-hdsemg"   # the decomposed recordings (PATH/ in README)

#: name -> argv (run with the current Python's neuromech; {out} is the temporary folder)
COMMANDS = {
    "design-fes": ["neuromech", "design-fes", str(EX / "design_fes_quadriceps.toml"), "-o", "{out}/schedule.csv"],
    "simulate-fes": ["neuromech", "simulate", str(EX / "fes_protocol.toml"), "-o", "{out}/fes.csv"],
    "identify-fes": ["neuromech", "identify", "{out}/fes.csv", "--muscle", str(EX / "fes_protocol.toml"),
                     "--params", "F_max,c1,c2,c3", "-o", "{out}/identified.toml"],
    "estimate-drive-ta": ["neuromech", "estimate-drive", str(DATA / "TA_35_D.mat"), "--muscle", "tibialis_caillet",
                          "--plateau-percent", "35", "-o", "{out}/drive.csv", "--quiet"],
    "bench-ocp": [sys.executable, "-m", "benchmarks.bench_ocp", "--pulses", "10", "30", "100", "--repeat", "3",
                  "--out", "{out}/bench_ocp.json"],
}


@dataclass(frozen=True)
class Number:
    name: str
    command: str
    read: str            # regex on the command's stderr, group 1; or "json:ROW_CASE:KEY" for bench-ocp
    readme: str          # regex on README.md, group "v" is the number
    fmt: str = "{}"      # how README writes it (from the float)
    timing: bool = False
    scale: float = 1.0


_DF = r"neuromech design-fes: "
NUMBERS = [
    Number("design-fes iterations", "design-fes", r"(\d+) iterations;",
           r"prints \(`python docs/make_numbers\.py`\): (?P<v>\d+) iterations", "{:.0f}"),
    Number("design-fes build", "design-fes", r"build ([\d.]+) s", r"iterations, build (?P<v>[\d.]+) s", "{:.2f}",
           timing=True),
    Number("design-fes solve", "design-fes", r"solve ([\d.]+) s", r"iterations, build [\d.]+ s, solve (?P<v>[\d.]+) s",
           "{:.2f}", timing=True),
    Number("design-fes charge", "design-fes", r"charge ([\d.e+]+) nC", r"charge (?P<v>[\d.]+) uC", "{:.2f}",
           scale=1e-3),
    Number("design-fes NRMSE exact", "design-fes", r"exact ([\d.]+) %", r"NRMSE against the target (?P<v>[\d.]+) %",
           "{:.2f}"),
    Number("design-fes NRMSE predicted", "design-fes", r"predicted ([\d.]+) %",
           r"NRMSE against the target [\d.]+ % \(the surrogate's prediction (?P<v>[\d.]+) %", "{:.2f}"),
    Number("design-fes model gap", "design-fes", r"prediction vs exact ([\d.]+) %",
           r"prediction against the exact model (?P<v>[\d.]+) %", "{:.2f}"),
    Number("bench-ocp 30 solve", "bench-ocp", "json:30 pulses:solve_s", r"30-pulse design .{0,80}?solves in (?P<v>[\d.]+) s",
           "{:.2f}", timing=True),
    Number("bench-ocp 30 build", "bench-ocp", "json:30 pulses:build_s", r"solves in [\d.]+ s \(build (?P<v>[\d.]+) s",
           "{:.2f}", timing=True),
    Number("bench-ocp 30 iterations", "bench-ocp", "json:30 pulses:iterations",
           r"\(build [\d.]+ s, (?P<v>\d+) iterations, exact NRMSE", "{:.0f}"),
    Number("bench-ocp 30 NRMSE", "bench-ocp", "json:30 pulses:nrmse_exact",
           r"iterations, exact NRMSE (?P<v>[\d.]+) %\)", "{:.2f}", scale=100.0),
    Number("bench-ocp 10 solve", "bench-ocp", "json:10 pulses:solve_s", r"\); 10 pulses (?P<v>[\d.]+) s", "{:.2f}",
           timing=True),
    Number("bench-ocp 100 solve", "bench-ocp", "json:100 pulses:solve_s", r"s, 100 pulses (?P<v>[\d.]+) s", "{:.1f}",
           timing=True),
    Number("identify F_max", "identify-fes", r"F_max\s+([\d.]+)", r"noise-free record: F_max (?P<v>[\d.]+) N", "{:.1f}"),
    Number("identify c2", "identify-fes", r"\nc2\s+([\d.]+)", r"noise-free record: F_max [\d.]+ N, .{0,40}?c2 (?P<v>[\d.]+)",
           "{:.3f}"),
    Number("estimate-drive TA fit", "estimate-drive-ta", r"fit NRMSE ([\d.]+) %",
           r"\| fit (?P<v>[\d.]+) %, r\(drive, CDR\)", "{:.2f}"),
    Number("identify c1", "identify-fes", r"\nc1\s+([\d.]+)", r"noise-free record: F_max [\d.]+ N, c1 (?P<v>[\d.]+)",
           "{:.3f}"),
    Number("identify c3", "identify-fes", r"\nc3\s+([\d.]+)", r"noise-free record: .{0,60}?c3 (?P<v>[\d.]+)",
           "{:.4f}"),
    Number("identify NRMSE", "identify-fes", r"fit NRMSE \(eq 29\): ([\d.]+) %",
           r"noise-free record: .{0,120}?fit NRMSE (?P<v>[\d.]+) %", "{:.3f}"),
]


def find(n: Number, text: str):
    """The match of ``n.readme`` in README's ``text`` (a space matches any run of white space, so
    README may wrap its lines anywhere)."""
    return re.search(n.readme.replace(" ", r"\s+"), text, flags=re.S)


def run_commands(names: set[str], out: Path) -> dict[str, str]:
    """Each command's stderr (bench-ocp: its JSON rows), in COMMANDS order."""
    got = {}
    order = list(COMMANDS)
    if "identify-fes" in names:
        names = names | {"simulate-fes"}
    for name in order:
        if name not in names:
            continue
        if name == "estimate-drive-ta" and not DATA.is_dir():
            print(f"{name}: skipped, no {DATA}", file=sys.stderr)
            continue
        argv = [a.replace("{out}", str(out)) for a in COMMANDS[name]]
        print(f"$ {' '.join(argv)}", file=sys.stderr)
        p = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"{name}: exit {p.returncode}\n{p.stderr}")
        got[name] = (out / "bench_ocp.json").read_text() if name == "bench-ocp" else p.stderr
    return got


def value(n: Number, outputs: dict[str, str]) -> float:
    text = outputs[n.command]
    if n.read.startswith("json:"):
        _, case, key = n.read.split(":")
        row = next(r for r in json.loads(text) if r["case"] == case and r.get("hessian", "gauss-newton") == "gauss-newton")
        return float(row[key]) * n.scale
    m = re.search(n.read, text)
    if m is None:
        raise SystemExit(f"{n.name}: {n.read!r} not found in the output of {n.command}:\n{text}")
    return float(m.group(1)) * n.scale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="update README.md")
    ap.add_argument("--check", action="store_true", help="exit 1 if a deterministic number differs")
    ap.add_argument("--only", nargs="*", choices=sorted(COMMANDS), help="run only these commands")
    args = ap.parse_args(argv)
    text = README.read_text()
    numbers = [n for n in NUMBERS if not args.only or n.command in args.only]
    with tempfile.TemporaryDirectory() as d:
        outputs = run_commands({n.command for n in numbers}, Path(d))
    differ = []
    for n in numbers:
        if n.command not in outputs:
            continue
        new = n.fmt.format(value(n, outputs))
        m = find(n, text)
        old = m.group("v") if m else None
        flag = "" if old == new else ("  <- README has " + (old if old is not None else "no such text"))
        print(f"{n.name:<28} {new:>10}{' (timing)' if n.timing else ''}{flag}")
        if m is None:
            differ.append(n.name)
            continue
        if old != new:
            if not n.timing:
                differ.append(n.name)
            text = text[:m.start("v")] + new + text[m.end("v"):]
    if args.write:
        from neuromech.result import atomic_write_text

        atomic_write_text(README, text)
        print(f"README.md updated ({len(numbers)} numbers)", file=sys.stderr)
    if args.check and differ:
        print(f"README differs from the commands: {', '.join(differ)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
