"""neuromech, ocp, estimation and batch load their public names on first use (neuromech.lazy), and the
command line loads only the plugin whose command runs: what `--help` and a command's start do not
use is not imported. Each check runs in a fresh interpreter, since this one has imported everything."""
from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

PACKAGES = ("neuromech", "ocp", "estimation", "batch")


def _fresh(code: str) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_export_is_its_submodules_object(pkg):
    mod = importlib.import_module(pkg)
    exports = mod._EXPORTS
    assert sorted(exports) == sorted(mod.__all__)
    for name, sub in exports.items():
        assert getattr(mod, name) is getattr(importlib.import_module(f"{pkg}.{sub}"), name), name
    assert set(mod.__all__) <= set(dir(mod))
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        getattr(mod, "no_such_name")


def test_importing_a_package_loads_none_of_its_modules():
    out = _fresh("import sys, ocp, estimation, batch; "
                 "print(sorted(m for m in sys.modules if m.split('.')[0] in ('ocp', 'estimation', 'batch')))")
    assert out == "['batch', 'estimation', 'ocp']"


def test_importing_neuromech_loads_neither_numpy_nor_casadi():
    out = _fresh("import sys, neuromech; "
                 "print(sorted(m for m in sys.modules if m.split('.')[0] in ('neuromech', 'numpy', 'casadi', 'scipy')))")
    assert out == "['neuromech', 'neuromech.lazy', 'neuromech.version']"
    # and the first use of a name loads what it needs
    out = _fresh("import neuromech as nm; p = nm.load_preset('fusion_M1'); print(type(p).__name__, nm.TYPES[0])")
    assert out.startswith("Parameters ")
    # a submodule reads as an attribute before anything imported it, as when the package was eager
    out = _fresh("import neuromech as nm; print(len(nm.parameters.SCHEMA) > 0, nm.errors.InputError.__name__)")
    assert out == "True InputError"


def test_the_studies_names_load_no_study_and_no_numpy():
    out = _fresh("import sys; from neuromech.studies import STUDY_NAMES; "
                 "print(len(STUDY_NAMES), sorted(m for m in sys.modules if m.split('.')[0] == 'numpy'))")
    assert out == "8 []"
    from neuromech import studies
    from neuromech.studies import runner
    assert studies.run_study is runner.run_study and studies.run_all is runner.run_all


def test_a_name_that_is_also_its_module_stays_the_function():
    # the import system binds a submodule on its package when it is first imported anywhere
    out = _fresh("import estimation, estimation.identify; from estimation import identify; "
                 "print(callable(identify), type(identify).__name__, type(estimation.identify).__name__)")
    assert out == "True function function"


def test_a_plugin_command_loads_its_plugin_alone():
    out = _fresh("import sys\nfrom neuromech.cli import main\n"
                 "try:\n    main(['predict-force', '--help'])\nexcept SystemExit:\n    pass\n"
                 "print('|', sorted(m for m in sys.modules if m.split('.')[0] in ('ocp', 'batch', 'estimation')))")
    loaded = out.rsplit("|", 1)[1].strip()
    assert "ocp" not in loaded and "batch" not in loaded
    assert "estimation.subject_cli" in loaded and "estimation.drive" not in loaded


def test_help_still_lists_every_command():
    out = _fresh("from neuromech.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass")
    for cmd in ("design-fes", "design-endurance", "control-fes", "estimate-drive", "identify",
                "calibrate-subject", "predict-force", "validate-units", "study", "simulate"):
        assert cmd in out, cmd
