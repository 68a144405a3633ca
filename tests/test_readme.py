"""README's code blocks run, and the numbers it quotes are what its commands print.

Every command line of README.md's code blocks (indented or fenced) is one test, in README order,
in one shared folder (``examples`` linked into it, ``PATH/`` read as the decomposed recordings'
folder), so that a command may use what an earlier one wrote (``identify fes.csv``):

* a synopsis line (placeholders such as ``CONFIG.toml``, ``[--plot FIG.png]``, ``TA|GM``): the
  command exists and its ``--help`` lists every option the line shows;
* a runnable line: run in-process through ``neuromech.cli.main``, exit code 0;
* the ``python`` block: executed;
* a command whose output README quotes (``docs/make_numbers.py``'s NUMBERS: design-fes,
  identify): each deterministic number it prints is the one README shows;
* lines in :data:`NOT_RUN` (installs, the test suite itself, a walkthrough's own files) and
  :data:`SLOW` (over ~20 s: ``-m slow``) are marked, with the reason in the test id.

Measured on the 2-core machine: ~35 s for the default set (the data ones included).
"""
from __future__ import annotations

import os
import re
import shlex
import sys
from pathlib import Path

import pytest

from neuromech.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DATA = ROOT.parent / "shared" / "data" / "decomposed-hdsemg"

#: substring of a README line -> why it is not run here (each must still match a line: no rot)
NOT_RUN = {
    "python3 -m venv": "installs into a fresh venv (CI does that); its neuromech part runs below",
    "pip install -e '.[studies]'": "an install",
    "pip install -e '.[joint]'": "an install",
    "calibrate-subject TA_35_D.mat --force TA_35_D_force.csv": "needs the force in N, made in docs/real-data.md",
    "predict-force TA_35_H.mat --muscle subject.toml": "needs calibrate-subject's subject.toml",
    "validate-units TA_35_D.mat --muscle subject.toml": "needs calibrate-subject's subject.toml",
}
#: substring of a README line -> why it is slow (more than ~20 s: run with -m slow)
SLOW = {
    "neuromech study examples/studies/sobol_fusion20.toml": "a Sobol study: 1664 runs, ~35-60 s (docs/batch.md)",
    "neuromech control-fes examples/configs/control_fes_quadriceps.toml": "60 s of closed loop, ~1-2 min (docs/ocp.md)",
    "neuromech estimate-drive PATH/TA_35_D.mat": "a whole real record, ~15-20 s; its quoted numbers are also "
                                                 "docs/make_numbers.py --check's",
    "neuromech design-endurance examples/configs/endurance_knee_extension.toml": "endurance on the knee, ~1 min (docs/ocp.md)",
    "neuromech control-fes examples/configs/control_knee_extension.toml": "60 s of closed loop on the knee, ~2-4 min",
    "neuromech design-endurance examples/configs/endurance_elbow_flexion.toml": "endurance on the elbow, ~1-4 min (docs/ocp.md)",
    "neuromech control-fes examples/configs/control_elbow_flexion.toml": "60 s of closed loop on the elbow, ~1-4 min",
}

#: substring of a README line -> it needs the joint extra (biorbd): skipped without it, run with the
#: extras (marker ``extras``)
JOINT = ("examples/configs/knee_extension_fes.toml", "examples/configs/elbow_flexion_fes.toml",
         "examples/configs/design_knee_extension.toml", "examples/configs/endurance_knee_extension.toml",
         "examples/configs/control_knee_extension.toml", "examples/configs/endurance_elbow_flexion.toml",
         "examples/configs/control_elbow_flexion.toml", "examples/configs/design_elbow_flexion.toml")

#: a placeholder: CONFIG.toml, OUT.csv, FORCE, DIR (not a value such as TA or GM, nor a recording's name)
PLACEHOLDER = re.compile(r"^[A-Z][A-Z0-9_]{2,}(\.[a-z]+)?$")


def code_lines() -> list[tuple[int, str, str]]:
    """(line number, kind, text): kind ``shell`` (a command line) or ``python`` (a whole block)."""
    out, fence, block, start = [], None, [], 0
    for i, line in enumerate(README.read_text().splitlines(), 1):
        if line.startswith("```"):
            if fence is None:
                fence, block, start = line[3:].strip(), [], i
            else:
                if fence == "python":
                    out.append((start, "python", "\n".join(block)))
                fence = None
            continue
        if fence is not None:
            block.append(line)
        elif line.startswith("    ") and line.strip():
            text = line.strip()
            if text.split()[0] in ("neuromech", "python3", "pip", "python"):
                out.append((i, "shell", text))
    return out


def _strip_comment(text: str) -> str:
    return re.split(r"\s+#\s", text, maxsplit=1)[0].strip()


def _commands(text: str) -> list[list[str]]:
    """The ``neuromech ...`` parts of a line (``a && b`` split), as argv lists without the program."""
    parts = [shlex.split(p) for p in _strip_comment(text).split("&&")]
    return [p[1:] for p in parts if p and p[0] == "neuromech"]


def _is_synopsis(argv: list[str]) -> bool:
    return any("[" in a or "|" in a or (PLACEHOLDER.match(a) and not (DATA / a).exists()) for a in argv[1:])


def _cases():
    cases = []
    for line, kind, text in code_lines():
        marks, reason = [], None
        for key, why in NOT_RUN.items():
            if key in text and not (key == "python3 -m venv" and "pytest" not in text):
                reason = why
        if kind == "shell" and "pytest" in text:
            reason = "the test suite itself"
        for key, why in SLOW.items():
            if key in text:
                marks.append(pytest.mark.slow)
        if "PATH/" in text:
            marks.append(pytest.mark.data)
        if any(k in text for k in JOINT):
            marks.append(pytest.mark.extras)
        cases.append(pytest.param(kind, text, reason, marks=marks, id=f"L{line}"))
    return cases


def _make_numbers():
    """docs/make_numbers.py as a module (registered: its dataclasses look their module up)."""
    import importlib.util

    if "make_numbers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("make_numbers", ROOT / "docs" / "make_numbers.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules["make_numbers"] = mod
        spec.loader.exec_module(mod)
    return sys.modules["make_numbers"]


def check_quoted_numbers(argv: list[str], stderr: str) -> int:
    """README's numbers from this command's output (docs/make_numbers.py): the deterministic ones
    must be what it printed. Returns how many were checked."""
    mn = _make_numbers()
    text = README.read_text()
    checked = 0

    def start(a):   # identify's --start: two commands differ only there
        return a[a.index("--start") + 1] if "--start" in a else None

    for name, cmd in mn.COMMANDS.items():
        if cmd[0] != "neuromech" or cmd[1] != argv[0] or Path(cmd[2]).name != Path(argv[1]).name \
                or start(cmd) != start(argv):
            continue
        for n in mn.NUMBERS:
            if n.command != name or n.timing or n.file != "README.md":
                continue
            m = mn.find(n, text)
            assert m, f"README lost the text of {n.name!r} (docs/make_numbers.py)"
            new = n.fmt.format(mn.value(n, {name: stderr}))
            assert m.group("v") == new, f"README says {m.group('v')} for {n.name}, the command prints {new}"
            checked += 1
    return checked


def test_every_quoted_number_is_found_where_it_is_quoted():
    """Each number docs/make_numbers.py checks still has its text in the file that quotes it (the
    prose and the generator cannot drift apart unseen); every quoting file is one a user reads."""
    mn = _make_numbers()
    files = {}
    for n in mn.NUMBERS:
        text = files.setdefault(n.file, (ROOT / n.file).read_text())
        assert mn.find(n, text), f"{n.file} lost the text of {n.name!r} (docs/make_numbers.py)"
        assert n.command in mn.COMMANDS
    assert set(files) >= {"README.md", "docs/ocp.md", "examples/ocp_free_timing.py"}


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("readme")
    (d / "examples").symlink_to(ROOT / "examples")
    return d


def test_the_tables_name_lines_that_exist():
    text = README.read_text()
    for key in list(NOT_RUN) + list(SLOW):
        assert key in text, f"README no longer has {key!r}: update tests/test_readme.py"
    assert len(code_lines()) >= 25


@pytest.mark.parametrize("kind,text,reason", _cases())
def test_readme_code(kind, text, reason, workdir, monkeypatch, capsys):
    if reason and not (text.startswith("python3 -m venv") and "reproduce" in text):
        pytest.skip(reason)
    monkeypatch.chdir(workdir)
    if any(k in text for k in JOINT):
        pytest.importorskip("biorbd_casadi")
    if kind == "python":
        exec(compile(text, str(README), "exec"), {"__name__": "readme"})
        return
    for argv in _commands(text):
        if _is_synopsis(argv):
            assert cli_main([argv[0], "--help"]) == 0
            shown = capsys.readouterr().out
            for opt in (a.strip("[]") for a in argv[1:]):
                if opt.startswith("-"):
                    assert re.search(rf"(^|\s|,){re.escape(opt)}\b", shown), f"{argv[0]} --help lacks {opt}"
            continue
        if any("PATH/" in a for a in argv):
            if not DATA.is_dir():
                pytest.skip(f"no {DATA}")
            argv = [a.replace("PATH/", f"{DATA}{os.sep}") for a in argv]
        if argv[0] in ("estimate-drive", "calibrate-subject") and "--quiet" not in argv:
            argv = argv + ["--quiet"]
        code = cli_main(argv)
        err = capsys.readouterr().err
        assert code == 0, f"neuromech {' '.join(argv)}: exit {code}: {err}"
        quoted = argv[0] in ("design-fes", "identify") and not any(k in text for k in JOINT)   # none quoted on a joint
        if quoted or (argv[0] == "estimate-drive" and "TA_35_D" in argv[1]):
            assert check_quoted_numbers(argv, err) >= (1 if argv[0] == "estimate-drive" else 5)


def test_ci_installs_every_extra_with_test_and_checks_the_numbers():
    """.ci/run's second environment installs every extra pyproject.toml declares together with
    [test] and runs the `extras` tests with openhdemg required; it runs make_numbers --check and,
    after the default suite, the slow tests; README says what each extra pins and shows the same
    install, and that CI runs the slow tests."""
    try:
        import tomllib
    except ModuleNotFoundError:   # Python 3.10
        import tomli as tomllib

    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    ci = (ROOT / ".ci" / "run").read_text()
    installs = [set(m.split(",")) for m in re.findall(r"pip install -q -e '\.\[([\w,]+)\]'", ci)]
    assert {"test"} in installs and extras in installs, (extras, installs)
    assert 'NEUROMECH_REQUIRE_OPENHDEMG=1 python -m pytest -q -m "extras' in ci
    assert "python docs/make_numbers.py --check" in ci
    # the slow tests, in the default environment, after the default suite; README says so
    lines = [ln.strip() for ln in ci.splitlines()]
    assert lines.index("python -m pytest -q -m slow --deselect tests/test_fuzz.py::test_fuzz_long") == lines.index("python -m pytest -q -n auto") + 2
    text = README.read_text()
    assert "pip install -e '.[test]' && python -m pytest -q -n auto\n" in text   # the command CI runs
    assert "CI runs them too, after it: `python -m pytest -q -m slow --deselect tests/test_fuzz.py::test_fuzz_long`" in text
    shown = re.search(r"pip install -e '\.\[(test,[\w,]+)\]' && NEUROMECH_REQUIRE_OPENHDEMG=1", text)
    assert shown and set(shown.group(1).split(",")) == extras
    for name in extras - {"test"}:
        assert f"`{name}` (" in text, name
