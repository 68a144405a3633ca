"""Property-based fuzzing of the command line and the Python API.

Generated configs and arguments (wrong types, extremes, NaN/inf strings, deep nesting, huge arrays,
unicode, missing and unknown keys, odd output paths, damaged input files) for ``simulate``,
``design-fes``, ``estimate-drive``, ``identify``, ``study`` and the real-data commands
(``calibrate-subject``, ``predict-force``, ``validate-units``: damaged .mat recordings, odd sampling
rates and durations, hostile openhdemg emgfiles too: deep JSON, huge numbers, gzip bombs), run in-process through
``neuromech.cli.main`` on tiny muscles and short runs. The property:

* exit 0, and every file written holds only finite numbers; or
* exit 2, exactly one line ``neuromech: error: ...`` on stderr (no warning either), and nothing
  written anywhere (the run's folder is unchanged); or, for the commands that solve (design-fes,
  estimate-drive, identify, calibrate-subject), exit 1 with one line naming the failed solve, nothing written;
* never an exception out of ``main()``, never a traceback.

The Python API: the public functions either return (finite results) or raise an exception of
:mod:`neuromech.errors`; never a NaN result, never another exception. The same for the emgfile
reader and for the size checks made before the work (``neuromech.limits``, ``ocp.checks``).

The default profile (``derandomize``: the same examples every run, ~20-30 s in all) runs in the
default suite; ``pytest -m slow tests/test_fuzz.py`` runs the long profile (random, 10x the examples).
"""
from __future__ import annotations

import contextlib
import copy
import gzip
import io
import json
import math
import os
import tempfile
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

import neuromech as nm  # noqa: E402
from neuromech import cli, errors  # noqa: E402

# random overrides may set fatigue values with fatigue off: accepted with a NeuromechWarning (by
# design, tests/test_fatigue.py checks it); here it is noise
pytestmark = [pytest.mark.filterwarnings("ignore::neuromech.errors.NeuromechWarning"),
              pytest.mark.extras]   # no warning under any extra's pins either: CI runs it again with every extra

# ----------------------------------------------------------------------------- profiles

_COMMON = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck), print_blob=True)


def profile(n: int):
    """Settings of one property: ``n`` examples in the default suite (derandomized), 10 n random
    ones under the slow marker (``NEUROMECH_FUZZ=slow``, set by the slow tests below)."""
    if os.environ.get("NEUROMECH_FUZZ") == "slow":
        return settings(max_examples=10 * n, derandomize=False, **_COMMON)
    return settings(max_examples=n, derandomize=True, **_COMMON)


# ----------------------------------------------------------------------------- values

class Deep:
    """A value nested ``n`` levels deep, written as TOML text directly (no Python recursion)."""

    def __init__(self, n: int, table: bool = False):
        self.n, self.table = n, table


class Huge:
    """An array of ``n`` copies of ``item`` (TOML text)."""

    def __init__(self, n: int, item: str):
        self.n, self.item = n, item


WEIRD_STRINGS = ["nan", "inf", "-inf", "NaN", "+inf", "1e999", "-1e999", "", " ", "\u202e", "🦶", "a\nb",
                 "0x10", "1_000", "true", "-0", "1e-400", "∞", "Ω.csv", "../..", "/dev/null", "~", "\x00",
                 "S", "FF", "hill", "twitch", "voluntary", "stimulation", "spike_trains", "points", "max"]
NUMBERS = [0, 1, -1, 2, 3, 7, 20, 100, 1000, 2**31 - 1, 2**31, 2**32 + 1, 2**63 - 1, -2**63, 10**30,
           0.0, -0.0, 1e-300, 5e-324, 1e-9, 0.001, 0.02, 0.05, 0.1, 0.5, 0.99, 1.5, 3.15, 50.0, 1e6,
           1e300, 1.7976931348623157e308, math.nan, math.inf, -math.inf]

scalars = st.one_of(
    st.sampled_from(NUMBERS),
    st.integers(min_value=-2**70, max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.sampled_from(WEIRD_STRINGS),
    st.text(max_size=12),
)
#: values a config could hold (in range or near it): most accepted runs come from these
plausible = st.one_of(st.floats(1e-3, 1e3), st.sampled_from([0.001, 0.01, 0.05, 0.1, 0.2, 1.0, 2.0, 10.0, 50.0, 300.0,
                                                             1e4, 2e4, 1e-4, 5e-5]),
                      st.integers(1, 60), st.sampled_from(["hill", "twitch", "fusion_M1", "tibialis", "exact"]),
                      st.booleans())
weird = st.one_of(
    scalars,
    st.recursive(scalars, lambda ch: st.lists(ch, max_size=4)
                 | st.dictionaries(st.text(min_size=1, max_size=6), ch, max_size=3), max_leaves=8),
    st.builds(Deep, st.sampled_from([31, 33, 40, 120, 700]), st.booleans()),
    st.builds(Huge, st.sampled_from([1000, 50000]), st.sampled_from(["0.0", "1.0", "nan", "{}", "[]", '"x"'])),
)
values = st.one_of(plausible, weird)


def toml_key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "_-" for c in k) and k.isascii() else toml_value(k)


def toml_value(v) -> str:
    if isinstance(v, Deep):
        return ("{a = " * v.n + "1" + "}" * v.n) if v.table else ("[" * v.n + "]" * v.n)
    if isinstance(v, Huge):
        return "[" + ", ".join([v.item] * v.n) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):   # a TOML basic string: quotes, backslashes and control characters escaped
        return '"' + "".join(("\\" + c) if c in '"\\' else (f"\\u{ord(c):04x}" if ord(c) < 0x20 or c == "\x7f"
                                                            else c) for c in v) + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(d: dict) -> str:
    """Top-level keys as ``key = value`` lines, everything below inline."""
    return "".join(f"{toml_key(k)} = {toml_value(v)}\n" for k, v in d.items())


# ----------------------------------------------------------------------------- configs

SIM = {"preset": "fusion_M1", "parameters": {"anatomy": {"n_units": 10}},
       "input": {"kind": "stimulation",
                 "trains": [{"onset_s": 0.01, "duration_s": 0.04, "frequency_Hz": 50.0, "intensity_mA": 3.15}]},
       "simulation": {"duration_s": 0.05}}
VOLUNTARY_INPUT = {"kind": "voluntary", "drive": {"shape": "points", "time_s": [0.0, 0.05], "percent": [0.0, 60.0]},
                   "seed": 1}
DESIGN = {"preset": "fusion_M1", "parameters": {"anatomy": {"n_units": 20}},
          "target": {"shape": "plateau", "level_N": 0.3, "duration_s": 0.2, "scale": "max"},
          "pulses": {"n_pulses": 3, "frequency_Hz": 20.0}, "solver": {"max_iter": 8}}
STUDY = {"base": copy.deepcopy(SIM),
         "design": {"kind": "grid", "parameters": {"mechanics.F_max_N": [300.0, 400.0]}}}

SIM_PATHS = ["preset", "preset_file", "description", "parameters", "parameters.anatomy.n_units",
             "parameters.mechanics.F_max_N", "parameters.mechanics.k_s1_N_per_m", "parameters.mechanics.mass_kg",
             "parameters.mechanics.L_c_rest_m", "parameters.voluntary.a", "parameters.calcium.S.tau_1_s",
             "parameters.anatomy.type_fractions.S", "parameters.anatomy.submuscles", "parameters.stimulation.c3",
             "input", "input.kind", "input.trains", "input.trains.0", "input.trains.0.onset_s",
             "input.trains.0.duration_s", "input.trains.0.frequency_Hz", "input.trains.0.intensity_mA",
             "input.trains.0.pulse_width_us", "input.pulses_csv", "input.drive", "input.seed", "input.path",
             "simulation", "simulation.duration_s", "simulation.dt_s", "simulation.output_dt_s",
             "simulation.model", "simulation.lump"]
DESIGN_PATHS = ["preset", "horizon_s", "warm_start", "parameters.anatomy.n_units", "target", "target.shape",
                "target.level_N", "target.duration_s", "target.scale", "target.quantity", "target.time_s",
                "target.force_N", "pulses", "pulses.n_pulses", "pulses.frequency_Hz", "pulses.onset_s",
                "pulses.time_s", "pulses.intensity_mA", "decision.variables", "objective.tracking",
                "objective.charge", "bounds.intensity_mA", "bounds.force_max_N", "solver.max_iter",
                "solver.tol", "solver.hessian", "solver.dt_s", "solver.print_level", "solver.acceptable_iter"]
STUDY_PATHS = ["seed", "description", "base", "base.preset", "base.simulation.duration_s",
               "base.parameters.anatomy.n_units", "base_config", "design", "design.kind", "design.parameters",
               "design.parameters.mechanics.F_max_N", "design.n_samples", "design.n_base", "outputs"]


def paths(known):
    unknown = st.lists(st.text(min_size=1, max_size=5), min_size=1, max_size=3).map(".".join)
    return st.integers(0, 9).flatmap(lambda n: st.sampled_from(known) if n < 8 else unknown)


def mutations(known):
    op = st.one_of(st.tuples(st.just("set"), paths(known), values),
                   st.tuples(st.just("del"), st.sampled_from(known), st.none()))
    return st.integers(0, 9).flatmap(lambda n: st.just([]) if n < 2 else st.lists(op, min_size=1, max_size=1 if n < 7 else 3))


def apply(base: dict, ops) -> dict:
    d = copy.deepcopy(base)
    for kind, path, value in ops:
        parts = path.split(".")
        node = d
        for p in parts[:-1]:
            if not isinstance(node, (dict, list)):   # a list item that is a scalar: nothing inside
                break
            if isinstance(node, list):
                if p.isdigit() and int(p) < len(node):
                    node = node[int(p)]
                    continue
                break
            if not isinstance(node.get(p), (dict, list)):
                if kind == "del":
                    break
                node[p] = {}
            node = node[p]
        else:
            last = parts[-1]
            if not isinstance(node, (dict, list)):
                continue
            if isinstance(node, list):
                if last.isdigit() and int(last) < len(node):
                    if kind == "del":
                        del node[int(last)]
                    else:
                        node[int(last)] = value
            elif kind == "del":
                node.pop(last, None)
            else:
                node[last] = value
    return d


def config_text(base, known):
    """TOML text of a mutated config, or a damaged file (bytes)."""
    plain = st.builds(lambda ops: toml_text(apply(base, ops)), mutations(known))
    damaged = st.one_of(
        st.builds(lambda ops, cut: toml_text(apply(base, ops))[:cut], mutations(known), st.integers(0, 200)),
        st.binary(max_size=40),
        st.text(max_size=40),
        st.just("\ufeff" + toml_text(base)),
    )
    return st.integers(0, 9).flatmap(lambda n: plain if n < 8 else damaged)   # 80 % well-formed


def set_args(known):
    item = st.one_of(st.builds(lambda k, v: f"{k}={toml_value(v)}", paths(known), values),
                     st.sampled_from(WEIRD_STRINGS), st.builds(lambda k, s: f"{k}={s}", paths(known),
                                                               st.sampled_from(WEIRD_STRINGS)))
    items = st.integers(0, 9).flatmap(lambda n: st.just([]) if n < 6 else st.lists(item, min_size=1, max_size=2))
    return items.map(lambda xs: [a for x in xs for a in ("--set", x)])


OUT_NAMES = ["out.csv"] * 12 + ["sub/dir/out.csv", "loop", "loop/x.csv", "file/x.csv", "folder",
             "ünï©ødé.csv", "a" * 300 + ".csv", "", " ", "a\x00b.csv", "file", "in.csv", "c.toml", "/dev/null"]
out_names = st.integers(0, 9).flatmap(lambda n: st.just("out.csv") if n < 7 else st.sampled_from(OUT_NAMES))
weird_args = st.one_of(st.sampled_from(["0", "-1", "nan", "inf", "1e999", "", "abc", "1:2", ":", "0:0.1",
                                        "2147483648", str(2**64), "-0", "1e-300", "🦶", "F_max=1:2"]),
                       st.text(max_size=8))


# ----------------------------------------------------------------------------- running

def listing(root: Path) -> dict:
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            try:
                st_ = os.lstat(p)
                # a folder's mtime moves with the writability probe (a file made and removed)
                out[str(p.relative_to(root))] = "dir" if p.is_dir() else (st_.st_size, st_.st_mtime_ns)
            except OSError:
                pass
    return out


def setup_dir(d: Path) -> None:
    (d / "loop").symlink_to(d / "loop2")
    (d / "loop2").symlink_to(d / "loop")
    (d / "file").write_text("x")
    (d / "folder").mkdir()


def write_input(path: Path, content) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8", errors="surrogatepass")


def run_main(argv) -> tuple[int, str, list]:
    err = io.StringIO()
    with warnings.catch_warnings(record=True) as caught, contextlib.redirect_stderr(err), \
            contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("always")
        try:
            code = cli.main([str(a) for a in argv])
        except BaseException as e:   # the property: nothing escapes main()
            raise AssertionError(f"main({argv!r}) raised {type(e).__name__}: {e}") from e
    return code, err.getvalue(), [str(w.message) for w in caught]


def finite_file(p: Path) -> None:
    text = p.read_text() if p.suffix in (".csv", ".toml") else ""
    lines = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    if lines and "=" not in lines[0] and not lines[0].startswith("["):   # a CSV (identify -o x.csv: TOML)
        for ln in lines[1:]:
            for x in ln.split(","):
                try:
                    v = float(x)
                except ValueError:   # a text column (a study's status, error) or an empty cell
                    continue
                assert math.isfinite(v), f"{p}: {ln}"
    elif lines:
        def walk(v):
            if isinstance(v, float):
                assert math.isfinite(v), p
            elif isinstance(v, dict):
                for x in v.values():
                    walk(x)
            elif isinstance(v, list):
                for x in v:
                    walk(x)
        walk(tomllib.loads(p.read_text()))


#: exit codes met, per command (test_fuzz_reached_both_outcomes)
STATS: dict = {}


def check(argv, d: Path, before: dict, may_fail: bool = False) -> int:
    code, err, warned = run_main(argv)
    STATS.setdefault(argv[0], Counter())[code] += 1
    lines = err.strip().splitlines()
    assert "Traceback" not in err, err
    after = listing(d)
    if code == 0:
        for name in set(after) - set(before):
            p = d / name
            if p.is_file() and not p.is_symlink():
                finite_file(p)
        return code
    assert code in ((1, 2) if may_fail else (2,)), (code, err)
    assert len(lines) == 1 and lines[0].startswith("neuromech: error: "), (argv, err)
    assert not warned, (argv, err, warned)
    assert after == before, (argv, err, set(after) ^ set(before))
    return code


@contextlib.contextmanager
def workdir():
    old = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="nmfuzz-") as t:
        d = Path(t)
        setup_dir(d)
        os.chdir(d)
        try:
            yield d
        finally:
            os.chdir(old)


# ----------------------------------------------------------------------------- CLI properties

@profile(600)
@given(text=config_text(SIM, SIM_PATHS), sets=set_args(SIM_PATHS), out=out_names,
       voluntary=st.booleans(), model=st.sampled_from([None, None, "hill", "twitch", "nope", ""]),
       plot=st.sampled_from([None] * 8 + ["f.png", "f.xyz", "loop", "out.csv"]))
def test_fuzz_simulate(text, sets, out, voluntary, model, plot):
    if voluntary and isinstance(text, str) and text.startswith("preset"):
        text = text.replace(toml_value(SIM["input"]), toml_value(VOLUNTARY_INPUT), 1)
    with workdir() as d:
        write_input(d / "c.toml", text)
        argv = ["simulate", "c.toml", "-o", out, *sets]
        if model is not None:
            argv += ["--model", model]
        if plot is not None:
            argv += ["--plot", plot]
        check(argv, d, listing(d))


@profile(20)
@given(text=config_text(DESIGN, DESIGN_PATHS), sets=set_args(DESIGN_PATHS), out=out_names,
       forces=st.sampled_from([None] * 4 + ["loop", "folder", "out.csv", "f.csv"]))
def test_fuzz_design_fes(text, sets, out, forces):
    with workdir() as d:
        write_input(d / "c.toml", text)
        argv = ["design-fes", "c.toml", "-o", out, *sets] + (["--forces", forces] if forces else [])
        check(argv, d, listing(d), may_fail=True)


def record_text(kind: str) -> str:
    t = np.arange(0, 0.3, 0.01)
    f = 50.0 * (t > 0.05)
    rows = {"ok": [f"{a:.2f},{b:g}" for a, b in zip(t, f)],
            "nan": [f"{a:.2f},{'nan' if j == 5 else b}" for j, (a, b) in enumerate(zip(t, f))],
            "inf": [f"{a:.2f},{'inf' if j == 5 else b}" for j, (a, b) in enumerate(zip(t, f))],
            "unsorted": [f"{a:.2f},{b:g}" for a, b in zip(t[::-1], f)],
            "short": ["0.0,1.0"], "empty": [], "text": ["a,b", "ü,🦶"],
            "huge": [f"{a:.2f},1e308" for a in t]}[kind]
    return "time_s,force_N\n" + "\n".join(rows) + "\n"


records = st.integers(0, 9).flatmap(
    lambda n: st.just(record_text("ok")) if n < 6 else st.one_of(
        st.sampled_from(["nan", "inf", "unsorted", "short", "empty", "text", "huge"]).map(record_text),
        st.binary(max_size=30)))


def options(names):
    one = st.tuples(st.sampled_from(names), weird_args)
    return st.integers(0, 9).flatmap(lambda n: st.just([]) if n < 5 else st.lists(one, min_size=1, max_size=2))
MUSCLE = copy.deepcopy(SIM)


@profile(40)
@given(rec=records, muscle=config_text(MUSCLE, SIM_PATHS), out=out_names,
       opts=options(["--knot-spacing", "--bins", "--weight", "--window", "--mvc", "--plateau-percent", "--unit",
                     "--observe", "--column"]))
def test_fuzz_estimate_drive(rec, muscle, out, opts):
    with workdir() as d:
        write_input(d / "in.csv", rec)
        write_input(d / "c.toml", muscle)
        argv = ["estimate-drive", "in.csv", "--muscle", "c.toml", "-o", out, "--knot-spacing", "0.05",
                "--bins", "2"] + [a for o in opts for a in o]
        check(argv, d, listing(d), may_fail=True)


@profile(50)
@given(rec=records, muscle=config_text(MUSCLE, SIM_PATHS), out=out_names,
       params=st.sampled_from(["F_max"] * 4 + ["c1", "nope", "", "F_max,F_max", "F_max,c1,c2,c3", "🦶"]),
       opts=options(["--bounds", "--start", "--multistart", "--seed", "--step", "--output-dt", "--unit", "--column"]))
def test_fuzz_identify(rec, muscle, out, params, opts):
    with workdir() as d:
        write_input(d / "in.csv", rec)
        write_input(d / "c.toml", muscle)
        argv = ["identify", "in.csv", "--muscle", "c.toml", "--params", params, "-o", out,
                "--output-dt", "0.01"] + [a for o in opts for a in o]
        check(argv, d, listing(d), may_fail=True)


# ----------------------------------------------------------------------------- real-data commands

FS = 2048.0


def mat_bytes(kind: str) -> bytes:
    """A decomposed recording (DEMUSE layout) of 1 s, 4 units at 12-20 Hz, or a damaged one."""
    import scipy.io

    trains = [np.arange(0.1 + 0.05 * j, 0.9, 1.0 / (12 + 2 * j)) for j in range(4)]
    mp = np.empty((1, 4), dtype=object)
    for j, tr in enumerate(trains):
        mp[0, j] = (np.round(tr * FS) + 1.0).reshape(1, -1)
    data = {"fsamp": np.array([[FS]]), "MUPulses": mp, "ref_signal": np.linspace(0, 1, int(FS)).reshape(1, -1)}
    if kind == "no_pulses":
        data.pop("MUPulses")
    elif kind == "no_fsamp":
        data.pop("fsamp")
    elif kind == "no_ref":
        data.pop("ref_signal")
    elif kind == "nan_pulse":
        mp[0, 1] = np.array([[10.0, np.nan, 30.0]])
    elif kind == "fraction":
        mp[0, 2] = np.array([[10.5, 20.0, 30.0]])
    elif kind == "short_units":
        for j in range(4):
            mp[0, j] = mp[0, j][:, :2]
    elif kind == "fsamp_huge":
        data["fsamp"] = np.array([[1e12]])
    elif kind == "fsamp_nan":
        data["fsamp"] = np.array([[np.nan]])
    elif kind == "ref_2d":
        data["ref_signal"] = np.zeros((3, 100))
    elif kind == "empty":
        data["MUPulses"] = np.empty((1, 0), dtype=object)
    elif kind.startswith("fsamp="):      # odd but once-allowed rates: the same indices, other times
        data["fsamp"] = np.array([[float(kind[6:])]])
    elif kind == "lone_pulse":           # one unit's discharge at index 1e12 (4.9e8 s)
        mp2 = np.empty((1, 5), dtype=object)
        mp2[0, :4] = mp[0, :]
        mp2[0, 4] = np.array([[1e12]])
        data["MUPulses"] = mp2
        data.pop("ref_signal")
    elif kind == "short_ref":            # the force ends before the last discharge
        data["ref_signal"] = data["ref_signal"][:, :int(0.5 * FS)]
    buf = io.BytesIO()
    scipy.io.savemat(buf, data)
    return buf.getvalue()


MAT_KINDS = ["no_pulses", "no_fsamp", "no_ref", "nan_pulse", "fraction", "short_units", "fsamp_huge",
             "fsamp_nan", "ref_2d", "empty", "fsamp=1e6", "fsamp=3e5", "fsamp=100", "fsamp=1e-9", "fsamp=4096",
             "fsamp=1000", "lone_pulse", "short_ref"]
# the kind, not the bytes (a failing example's report stays readable); "garbage:..." is raw bytes
mats = st.integers(0, 9).flatmap(
    lambda n: st.just("ok") if n < 5 else st.one_of(st.sampled_from(MAT_KINDS),
                                                    st.binary(max_size=40).map(lambda b: "garbage:" + b.hex())))


def mat_content(kind: str) -> bytes:
    return bytes.fromhex(kind[8:]) if kind.startswith("garbage:") else mat_bytes(kind)


def force_1s(kind: str) -> str:
    t = np.arange(0, 1.0, 0.005)
    f = 20.0 * np.sin(np.pi * t) ** 2
    rows = {"ok": [f"{a:.3f},{b:.4f}" for a, b in zip(t, f)],
            "short": [f"{a:.3f},{b:.4f}" for a, b in zip(t[:50], f[:50])],
            "nan": [f"{a:.3f},{'nan' if j == 9 else b}" for j, (a, b) in enumerate(zip(t, f))],
            "flat": [f"{a:.3f},1.0" for a in t], "huge": [f"{a:.3f},1e300" for a in t]}[kind]
    return "time_s,force_N\n" + "\n".join(rows) + "\n"


forces_1s = st.integers(0, 9).flatmap(
    lambda n: st.just(force_1s("ok")) if n < 6 else st.one_of(
        st.sampled_from(["short", "nan", "flat", "huge"]).map(force_1s), st.just("force,N\n1,2\n"),
        st.binary(max_size=30)))
SMALL_POOL = {"preset": "tibialis_caillet", "parameters": {"anatomy": {"n_units": 20}}}
SMALL_POOL_PATHS = ["preset", "parameters", "parameters.anatomy.n_units", "parameters.mechanics.F_max_N",
                    "parameters.reconstruction.drive_offset_Hz", "parameters.reconstruction.min_rate_Hz",
                    "calibration", "calibration.base_preset"]


DURATIONS = ["1.5", "3", "0.5", "5000", "5000.01", "6000", "2e4", "1e7", "1e300", "1e-300", "-1", "nan"]
durations = st.integers(0, 9).flatmap(lambda n: st.just([]) if n < 5 else st.sampled_from(DURATIONS).map(
    lambda v: ["--duration", v]))


@profile(24)
@given(rec=mats, muscle=config_text(SMALL_POOL, SMALL_POOL_PATHS), out=out_names,
       opts=options(["--duration", "--plot"]), duration=durations)
def test_fuzz_predict_force(rec, muscle, out, opts, duration):
    with workdir() as d:
        write_input(d / "r.mat", mat_content(rec))
        write_input(d / "c.toml", muscle)
        argv = ["predict-force", "r.mat", "--muscle", "c.toml", "-o", out] + [a for o in opts for a in o] + duration
        check(argv, d, listing(d))


# ----------------------------------------------------------------------------- emgfile JSON (openhdemg)

def _emg_pulses() -> list:
    return [np.round(np.arange(0.1 + 0.05 * j, 0.9, 1.0 / (12 + 2 * j)) * FS).astype(int).tolist() for j in range(4)]


def _split(rows) -> str:
    return json.dumps({"columns": [0], "index": list(range(len(rows))), "data": rows})


def _deep(n: int, inner: str = "") -> str:
    return "[" * n + inner + "]" * n


#: Values of the emgfile's keys, as the JSON text openhdemg stores under each: odd, hostile, or fine
FSAMP_TEXTS = ["2048.0", "2048", "1000", "100000", "1e6", "100", "1e-9", "0", "-2048", "NaN", "Infinity", "1e400",
               "9" * 400, "9" * 5000, "[2048]", "true", '"2048"', "{}", _deep(5000), ""]
MUPULSES_TEXTS = ["[[1, 2, 3]]", "[]", "[[]]", "[[true, 200, 400]]", "[[1.5, 300, 600]]", "[[-1, 300, 600]]",
                  "[[1, 300, 1e400]]", "[[1, 300, NaN]]", "[[1, 300, " + "9" * 400 + "]]", "[[1, 1000000000000]]",
                  '[["1", "2"]]', "[[[1, 2]]]", "[{}]", _deep(900), _deep(5000), "[" * 3000, "7"]
REF_TEXTS = [_split([[0.0], [1.0]]), _split([[1.0], ["x"]]), _split([[1.0], [None]]), '{"data": [[1.0], [Infinity]]}',
             '{"data": [[' + "9" * 400 + "]]}", '{"data": ' + _deep(5000) + "}", '{"data": "x"}', "[]", '"x"',
             '{"data": [[]]}', '{"data": [[1e400]]}']


def emgfile_bytes(fs, mp, ref, top, pad, zipped) -> bytes:
    """An emgfile (openhdemg's JSON of JSON texts), its keys set from the lists above; ``top``:
    the document replaced by a hostile one; ``pad``: bytes of padding (a bomb once gzipped)."""
    if top is not None:
        text = {"deep": _deep(100_000), "list": "[1, 2]", "nan": "NaN", "int": "9" * 400, "cut": '{"FSAMP": "20',
                "bytes": "\udcff"}[top]
    else:
        doc = {"SOURCE": '"CUSTOMCSV"', "FSAMP": fs, "MUPULSES": mp, "REF_SIGNAL": ref,
               "EMG_LENGTH": str(int(FS))}
        if pad:
            doc["EXTRAS"] = '"' + " " * pad + '"'
        text = json.dumps(doc)
    b = text.encode("utf-8", "surrogateescape")
    return gzip.compress(b, 1) if zipped else b


emgfiles = st.integers(0, 9).flatmap(lambda n: st.builds(
    emgfile_bytes,
    st.just("2048.0") if n < 4 else st.sampled_from(FSAMP_TEXTS),
    st.just(json.dumps(_emg_pulses())) if n < 4 else st.one_of(st.sampled_from(MUPULSES_TEXTS),
                                                                st.just(json.dumps(_emg_pulses()))),
    st.just(_split([[float(v)] for v in np.linspace(0, 20, int(FS))])) if n < 5 else st.sampled_from(REF_TEXTS),
    st.just(None) if n < 8 else st.sampled_from(["deep", "list", "nan", "int", "cut", "bytes"]),
    st.sampled_from([0] * 6 + [1000, 300_000, 3_000_000]),
    st.booleans()))


@pytest.fixture
def small_emgfile_cap(monkeypatch):
    """A 256 KiB cap on a decompressed emgfile, so that a generated 3 MB padding is a bomb."""
    from neuromech import limits

    monkeypatch.setattr(limits, "MAX_EMGFILE_BYTES", 256 << 10)


@profile(100)
@given(content=emgfiles)
def test_fuzz_emgfile_reader(small_emgfile_cap, content):
    """``read_emgfile`` / ``load_recording`` of a generated emgfile: the recording, or one
    InputError line; never another exception (RecursionError, OverflowError, MemoryError)."""
    from neuromech.io.emgfile import load_recording

    with tempfile.TemporaryDirectory(prefix="nmfuzz-") as t:
        p = Path(t) / "r.json"
        p.write_bytes(content)
        try:
            rec = load_recording(p, require_force=False)
        except errors.InputError as e:
            API_STATS["emgfile", "error"] += 1
            assert "\n" not in str(e) and str(e).startswith(str(p)), str(e)
            return
        except Exception as e:   # the property: nothing but an InputError
            raise AssertionError(f"{type(e).__name__}: {str(e)[:200]}") from e
    API_STATS["emgfile", "ok"] += 1
    assert np.all(np.isfinite(rec.spikes.times)) and np.all(np.isfinite(rec.force))
    assert 1e3 <= rec.fsamp_Hz <= 1e5 and rec.spikes.last_time() <= 5000.0


@profile(12)
@given(content=emgfiles, muscle=st.just(toml_text(SMALL_POOL)), duration=durations)
def test_fuzz_predict_force_emgfile(small_emgfile_cap, content, muscle, duration):
    with workdir() as d:
        write_input(d / "r.json", content)
        write_input(d / "c.toml", muscle)
        check(["predict-force", "r.json", "--muscle", "c.toml", "-o", "out.csv"] + duration, d, listing(d))


@profile(20)
@given(rec=mats, muscle=config_text(SMALL_POOL, SMALL_POOL_PATHS), out=out_names, force=forces_1s,
       use_force=st.booleans(), opts=options(["--window", "--unit", "--plateau-percent", "--plot"]))
def test_fuzz_validate_units(rec, muscle, out, force, use_force, opts):
    with workdir() as d:
        write_input(d / "r.mat", mat_content(rec))
        write_input(d / "c.toml", muscle)
        write_input(d / "f.csv", force)
        argv = ["validate-units", "r.mat", "--muscle", "c.toml", "-o", out, "--spikes", "s.csv"]
        argv += (["--force", "f.csv"] if use_force else []) + [a for o in opts for a in o]
        check(argv, d, listing(d))


@profile(6)
@given(rec=mats, muscle=config_text(SMALL_POOL, SMALL_POOL_PATHS), out=out_names, force=forces_1s,
       opts=options(["--plot", "--fit-gain"]))
def test_fuzz_calibrate_subject(rec, muscle, out, force, opts):
    with workdir() as d:
        write_input(d / "r.mat", mat_content(rec))
        write_input(d / "c.toml", muscle)
        write_input(d / "f.csv", force)
        argv = ["calibrate-subject", "r.mat", "--force", "f.csv", "--muscle", "c.toml", "-o", out, "--quiet"]
        argv += [a for o in opts if o[0] != "--fit-gain" for a in o] + (["--fit-gain"] if any(
            o[0] == "--fit-gain" for o in opts) else [])
        check(argv, d, listing(d), may_fail=True)


def test_calibrate_subject_whose_fit_is_unidentified_says_so_in_one_line():
    """Found by the long profile: a 1 s force on the whole tibialis_caillet pool leaves F_max
    unidentified (singular Jacobian); the command says so once, as every failed solve: exit 1, one
    "neuromech: error: calibrate-subject failed: ..." line naming the command once, nothing written."""
    with workdir() as d:
        write_input(d / "r.mat", mat_content("ok"))
        write_input(d / "c.toml", 'preset = "tibialis_caillet"\n')
        write_input(d / "f.csv", force_1s("ok"))
        before = listing(d)
        code, err, _ = run_main(["calibrate-subject", "r.mat", "--force", "f.csv", "--muscle", "c.toml", "-o",
                                 "out.csv", "--quiet"])
        assert code == 1, err
        check(["calibrate-subject", "r.mat", "--force", "f.csv", "--muscle", "c.toml", "-o", "out.csv", "--quiet"],
              d, before, may_fail=True)
        assert "neuromech: error: calibrate-subject failed: the 95 % interval of mechanics.F_max_N" in err, err
        assert err.count("calibrate-subject") == 1, err


@pytest.fixture(scope="module")
def threaded_studies():
    """``neuromech study`` on a LocalCluster of threads (starts in 0.1 s, not worker processes)."""
    pytest.importorskip("distributed")
    import batch.runner as runner

    real = runner.run_study
    runner.run_study = lambda *a, **kw: real(*a, **{**kw, "processes": False})
    yield
    runner.run_study = real


@profile(16)
@given(text=config_text(STUDY, STUDY_PATHS), out=st.sampled_from(["res"] * 6 + ["loop", "file", "file/x", "",
                                                                   "folder", "a\x00b", "ünï"]),
       opts=options(["--workers", "--chunk-size"]))
def test_fuzz_study(threaded_studies, text, out, opts):
    with workdir() as d:
        write_input(d / "s.toml", text)
        argv = ["study", "s.toml", "-o", out, "--no-progress", "--workers", "1"] + [a for o in opts for a in o]
        check(argv, d, listing(d))


def test_fuzz_reached_both_outcomes():
    """The generated inputs exercise accepted runs as well as refusals, for every command fuzzed
    above in this session (a fuzzer whose every input is refused early tests little)."""
    if not STATS:
        pytest.skip("no CLI fuzz test ran in this session")
    for command, codes in STATS.items():
        assert codes[0] >= 1 and codes[2] >= 1, (command, dict(codes))


# ----------------------------------------------------------------------------- write faults

#: exit codes of the write-fault runs (test_fuzz_write_faults_reached_every_outcome)
FAULT_STATS: Counter = Counter()
FAULT_SIM = {"preset": "fusion_M1", "parameters": {"anatomy": {"n_units": 20}},
             "input": {"kind": "stimulation", "trains": [{"onset_s": 0.02, "duration_s": 0.1, "frequency_Hz": 50.0,
                                                         "intensity_mA": 3.15}]},
             "simulation": {"duration_s": 0.1}}


class _Fault:
    """The ``k``-th file write of a command (0-based) fails with ``err``: in the write itself
    (after a partial write), or, ``at_commit``, at its rename into place."""

    def __init__(self, k: int, err: int, at_commit: bool):
        from neuromech.io import atomic

        self.k, self.err, self.at_commit, self.n, self.atomic = k, err, at_commit, 0, atomic

    def _hit(self) -> bool:
        self.n += 1
        return self.n == self.k + 1

    def __enter__(self):
        r = self.atomic
        self.real_w, self.real_r = r.atomic_write, os.replace
        if self.at_commit:
            def replace(src, dst):
                if ".tmp-neuromech-" in os.path.basename(str(src)) and "-old-" not in str(src) and self._hit():
                    raise OSError(self.err, os.strerror(self.err))
                return self.real_r(src, dst)
            os.replace = replace
        else:
            def atomic_write(path, write, suffix=""):
                if not self._hit():
                    return self.real_w(path, write, suffix)

                def half(tmp):
                    with open(tmp, "w") as f:
                        f.write("partial")
                    raise OSError(self.err, os.strerror(self.err))
                return self.real_w(path, half, suffix)
            r.atomic_write = atomic_write
        return self

    def __exit__(self, *exc):
        self.atomic.atomic_write, os.replace = self.real_w, self.real_r


def _no_reader_fifo(d: Path) -> str:
    os.mkfifo(d / "pipe")
    return "pipe"


@profile(12)
@given(command=st.sampled_from(["simulate"] * 3 + ["predict-force", "validate-units"]),
       k=st.integers(0, 5), err=st.sampled_from([28, 122, 5]),   # ENOSPC, EDQUOT, EIO
       at_commit=st.booleans(), old=st.booleans(), plot=st.sampled_from([0, 0, 0, 1, 2]),
       out=st.sampled_from(["f.csv", "pipe", "f.csv", "/dev/full", "f.csv", "/dev/null", "f.csv"]))
def test_fuzz_write_faults(command, k, err, at_commit, old, plot, out):
    """A failing write at the k-th file of a command's output set: exit 1, one line naming the
    file, the folder as before (the old outputs byte for byte, no temporary); or no fault met:
    exit 0, every output whole and every sidecar matching its CSV. A device or a pipe as -o:
    /dev/full exit 1, a pipe with no reader exit 2 (not a wait), /dev/null exit 0, nothing beside."""
    import errno as _errno
    import hashlib
    import json

    with workdir() as d:
        if out == "pipe":
            out = _no_reader_fifo(d)
        if command == "simulate":
            write_input(d / "c.toml", toml_text(FAULT_SIM))
            argv = ["simulate", "c.toml", "-o", out] + (["--plot", "f.png"] if plot else []) + (
                ["--emgfile", "f_trains.json"] if plot > 1 else [])
        else:
            write_input(d / "r.mat", mat_content("ok"))
            write_input(d / "c.toml", toml_text(SMALL_POOL))
            argv = [command, "r.mat", "--muscle", "c.toml", "-o", out] + (["--plot", "f.png"] if plot else [])
            if command == "validate-units":
                argv += ["--spikes", "s.csv"]
        if old:   # an older run's outputs: they must stay whole, byte for byte, when this one fails
            for name in ("f.csv", "f.json", "f.png", "f_trains.json", "s.csv", "s.json"):
                (d / name).write_bytes(b"old " + name.encode())
        before = listing(d)
        with _Fault(k, err, at_commit):
            code, stderr, _ = run_main(argv)
        FAULT_STATS[code] += 1
        lines = stderr.strip().splitlines()
        assert "Traceback" not in stderr, stderr
        after = listing(d)
        if code == 0:
            assert not [n for n in after if ".tmp-" in n], after
            for csv in d.glob("*.csv"):
                side = csv.with_suffix(".json")
                if side.exists() and side.read_bytes() != b"old f.json" and side.read_bytes() != b"old s.json":
                    meta = json.loads(side.read_text())
                    assert meta["file_sha256"] == hashlib.sha256(csv.read_bytes()).hexdigest(), csv
            assert out in ("f.csv", "/dev/null"), (argv, stderr)
            return
        assert len(lines) == 1 and lines[0].startswith("neuromech: error: "), (argv, stderr)
        assert after == before, (argv, stderr, set(after) ^ set(before))
        if out == "pipe":
            assert code == 2 and "no reader" in stderr, stderr
        else:
            assert code == 1, (argv, stderr)
            assert os.strerror(err) in stderr or (out == "/dev/full" and os.strerror(_errno.ENOSPC) in stderr), stderr
            assert "nothing was written" in stderr, stderr


def test_fuzz_write_faults_reached_every_outcome():
    """The fault runs met completed sets, failed ones, and refusals (the pipe)."""
    if not FAULT_STATS:
        pytest.skip("test_fuzz_write_faults did not run in this session")
    assert FAULT_STATS[0] >= 1 and FAULT_STATS[1] >= 1, dict(FAULT_STATS)


# ----------------------------------------------------------------------------- API property

API_ERRORS = (errors.InputError, errors.SolverError)
API_STATS: Counter = Counter()


def finite_result(r) -> None:
    if isinstance(r, nm.Result):
        for k, v in r.series.items():
            assert np.all(np.isfinite(v)), k
    elif isinstance(r, np.ndarray) and r.dtype.kind == "f":
        assert np.all(np.isfinite(r))


@pytest.fixture(scope="module")
def small():
    p = nm.load_preset("fusion_M1", {"anatomy.n_units": 10})
    return p, nm.Muscle.from_parameters(p)


api_numbers = st.one_of(st.floats(1e-3, 1e3), st.sampled_from([0.01, 0.02, 0.05, 0.1, 1.0, 10.0, 100.0, 1e4]),
                        st.sampled_from(NUMBERS), st.floats(allow_nan=True, allow_infinity=True),
                        st.integers(-2**70, 2**70), st.sampled_from(["1", None, True, [1.0], {}, np.float64(np.nan),
                                                                     np.int64(-1)]))
SCHEMA_KEYS = sorted(nm.parameters.SCHEMA)


@profile(900)
@given(call=st.sampled_from(["preset", "drive", "rpr", "train", "pulses", "simulate", "twitch", "voluntary",
                             "spikes"]),
       key=st.sampled_from(SCHEMA_KEYS + ["nope", "anatomy.submuscles", "mechanics"]),
       a=api_numbers, b=api_numbers, c=api_numbers,
       arr=st.lists(api_numbers, max_size=5))
def test_fuzz_api(small, call, key, a, b, c, arr):
    p, m = small

    def run():
        if call == "preset":
            return nm.load_preset("fusion_M1", {key: a, "anatomy.n_units": 10})
        if call == "drive":
            return nm.Drive(arr, arr[::-1])
        if call == "rpr":
            return nm.Drive.ramp_plateau_ramp(a, ramp_up_s=b, plateau_s=c)
        if call == "train":
            return nm.Stimulation.from_trains([nm.Train(onset_s=a, duration_s=b, frequency_Hz=c,
                                                        intensity_mA=3.0)], p).spike_trains(m, p)
        if call == "pulses":
            return nm.Stimulation.from_pulses(arr, intensity_mA=a, params=p)
        if call == "spikes":
            return nm.SpikeTrains.from_lists([arr] * 3, n_units=a)
        if call == "voluntary":
            return nm.voluntary_spike_trains(m, nm.Drive.ramp_plateau_ramp(50.0, 0.02, 0.02, 0.02), p, a, seed=b)
        q = p.override({key: a}) if key in nm.parameters.SCHEMA else p
        mq = nm.Muscle.from_parameters(q)
        spikes = nm.Stimulation.from_trains([nm.Train(onset_s=0.0, duration_s=0.03, frequency_Hz=50.0,
                                                      intensity_mA=q["stimulation"]["i_max_mA"])], q).spike_trains(mq, q)
        if call == "twitch":
            return nm.simulate_twitch(mq, spikes, q, 0.04)
        return nm.simulate(mq, spikes, q, 0.04)

    try:
        r = run()
    except API_ERRORS as e:
        API_STATS[call, "error"] += 1
        assert "\n" not in str(e), str(e)
        return
    except (TypeError, ValueError, OverflowError, ZeroDivisionError, IndexError, KeyError, AttributeError,
            RecursionError, FloatingPointError, RuntimeError) as e:
        raise AssertionError(f"{call}({key!r}, {a!r}, {b!r}, {c!r}, {arr!r}): {type(e).__name__}: {e}") from e
    API_STATS[call, "ok"] += 1
    finite_result(r)


# ----------------------------------------------------------------------------- caps before the work

@pytest.fixture(scope="module")
def quadriceps():
    p = nm.load_preset("quadriceps")
    return p, nm.Muscle.from_parameters(p)


cap_numbers = st.one_of(st.sampled_from([0.02, 0.1, 0.5, 1.0, 2.0, 4.0, 34.0, 600.0, 3600.0, 5000.0, 5000.5, 2e4, 1e7,
                                         1e300, 0.0, -1.0, math.nan, math.inf]), st.floats(1e-3, 1e4))


@profile(120)
@given(call=st.sampled_from(["prediction", "pool", "loo", "controller", "emgfile_size"]),
       duration=cap_numbers, n_units=st.sampled_from([20, 400, 3250, 100_000]), m=st.sampled_from([1, 3, 21, 150, 2000]),
       horizon=cap_numbers, step=st.sampled_from([0.02, 0.1, 0.5]), window=cap_numbers,
       groups=st.sampled_from([1, 40, 200, 1000, 100_000]))
def test_fuzz_caps(quadriceps, call, duration, n_units, m, horizon, step, window, groups):
    """The size checks made from the inputs alone (neuromech.limits, ocp.checks): pass, or one
    InputError line; never another exception. What passes is within the documented caps."""
    from neuromech import limits
    from neuromech.inference import limits as pool_limits
    from neuromech.engine.layout import MAX_STEPS
    from ocp.checks import MAX_CONTROL_STEPS, check_controller_size

    p = nm.load_preset("tibialis_caillet", {"anatomy.n_units": n_units}) if call in ("prediction", "pool") else None
    trains = [np.arange(0.5 + 0.01 * j, 3.0, 0.08) for j in range(m)]
    try:
        if call == "prediction":
            pool_limits.check_prediction("x", trains, p, duration)
        elif call == "pool":
            pool_limits.check_pool("x", trains, p, duration)
        elif call == "loo":
            pool_limits.check_leave_one_out("x", trains, duration)
        elif call == "controller":
            import ocp

            st_ = ocp.LoopSettings(duration_s=3600.0, horizon_s=horizon, step_s=step, window_s=window,
                                   update_period_s=step, max_groups=groups)
            st_.check()
            check_controller_size(st_, quadriceps[1])
        else:
            limits.check_emgfile_size("x", duration * 2048.0, m)
    except errors.InputError as e:
        API_STATS["caps " + call, "error"] += 1
        assert "\n" not in str(e) and str(e).startswith(("x: ", "controller.", "duration_s", "simulation.")), str(e)
        return
    except Exception as e:
        raise AssertionError(f"{call}: {type(e).__name__}: {e}") from e
    API_STATS["caps " + call, "ok"] += 1
    if call == "prediction":
        assert 0 < duration / 1e-4 <= MAX_STEPS and duration / 1e-3 <= 5e6
    if call == "pool" and math.isfinite(duration) and duration > 0:
        assert max(n_units - m, 0) * duration / 0.01 <= limits.MAX_POOL_GRID
    if call == "loo" and math.isfinite(duration) and duration > 0:
        used = sum(t.size >= limits.MIN_DISCHARGES for t in trains)   # the units with a rate (trains end at 3 s)
        assert used * used * max(duration / 0.01, 1.0) <= limits.MAX_LOO_WORK
    if call == "controller":
        assert round(horizon / step) <= MAX_CONTROL_STEPS and round(window / step) <= MAX_CONTROL_STEPS


# ----------------------------------------------------------------------------- long profile

@pytest.mark.slow
@pytest.mark.parametrize("name", ["test_fuzz_simulate", "test_fuzz_design_fes", "test_fuzz_estimate_drive",
                                  "test_fuzz_identify", "test_fuzz_study", "test_fuzz_api",
                                  "test_fuzz_predict_force", "test_fuzz_validate_units",
                                  "test_fuzz_calibrate_subject", "test_fuzz_write_faults", "test_fuzz_emgfile_reader",
                                  "test_fuzz_predict_force_emgfile", "test_fuzz_caps"])
def test_fuzz_long(name):
    """``pytest -m slow tests/test_fuzz.py``: the same properties, random, 10x the examples."""
    import subprocess
    import sys

    env = dict(os.environ, NEUROMECH_FUZZ="slow")
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow",
                        f"{__file__}::{name}"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
