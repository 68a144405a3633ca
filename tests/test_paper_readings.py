"""Issue 17: the readings study file parses, every reading is a valid parameter override, the table."""
import tomllib

from benchmarks.paper_readings import DEFAULT_STUDY, markdown_table
from neuromech.parameters import load_preset
from neuromech.studies import STUDY_NAMES


def test_every_reading_is_a_valid_override_of_its_presets():
    cfg = tomllib.loads(DEFAULT_STUDY.read_text())
    assert set(cfg["studies"]) <= set(STUDY_NAMES) and "fatigue" not in cfg["studies"]
    assert "baseline" in cfg["readings"] and cfg["readings"]["baseline"]["overrides"] == {}
    for name, r in cfg["readings"].items():
        for preset in r.get("presets", cfg["presets"]):
            p = load_preset(preset).override(r["overrides"])   # raises on an unknown key or bad value
            for k, v in r["overrides"].items():
                assert p.get_dotted(k) == v, (name, k)


def test_markdown_table_counts():
    res = {"a": {"findings": {"s:x": True, "s:y": False}, "held": 1},
           "b": {"findings": {"s:x": True, "s:y": True}, "held": 2}}
    t = markdown_table(res)
    assert "| `s:y` | 0 | 1 |" in t and "| **held** | **1** | **2** |" in t and "* R1: `b`" in t
