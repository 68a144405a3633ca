"""openhdemg emgfiles (neuromech.io.emgfile): our reader and writer, and openhdemg's
own reader and writer on them where the extra is installed (skipped cleanly otherwise)."""
from __future__ import annotations

import builtins
import gzip
import json
import os
from pathlib import Path

import numpy as np
import pytest

import neuromech as nm
from neuromech.io.emgfile import load_recording, read_emgfile, save_emgfile
from neuromech.errors import InputError
from neuromech.io.spikes import SpikeTrains

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "decomposed-hdsemg"

try:
    import matplotlib

    matplotlib.use("Agg")             # openhdemg's tools open windows otherwise
    import openhdemg.library as emg   # the extra
except Exception:   # ImportError, or its GUI toolkit missing
    emg = None
needs_openhdemg = pytest.mark.skipif(emg is None, reason="openhdemg (neuromech[openhdemg]) not installed")
pytestmark = pytest.mark.extras   # CI runs this module again where the openhdemg extra is installed
#: CI's extras environment sets it: there openhdemg must import, its tests must not skip
REQUIRE_OPENHDEMG = os.environ.get("NEUROMECH_REQUIRE_OPENHDEMG") == "1"


def test_openhdemg_is_importable_where_ci_requires_it():
    if not REQUIRE_OPENHDEMG:
        pytest.skip("NEUROMECH_REQUIRE_OPENHDEMG not set (CI's extras environment sets it)")
    import openhdemg.library  # noqa: F401  (the error, if any, says why it does not import)

    assert emg is not None


def _trains(fs=2048.0):
    rng = np.random.default_rng(0)
    # on the sample grid, as decomposed discharges are
    return SpikeTrains.from_lists([np.sort(rng.choice(np.arange(100, 4000), 40, replace=False)) / fs
                                   for _ in range(5)] + [np.empty(0)])


def test_roundtrip_keeps_trains_and_force(tmp_path):
    fs, dur = 2048.0, 2.5
    sp = _trains(fs)
    force = np.sin(np.arange(int(dur * fs)) / fs)
    p = tmp_path / "r.json"
    save_emgfile(p, sp, fs, dur, force=force)
    assert p.read_bytes()[:2] == b"\x1f\x8b"   # gzip, as openhdemg saves
    rec = load_recording(p, unit_order=None)
    assert rec.fsamp_Hz == fs and rec.n_decomposed == 5   # the silent train is not written
    for i in range(5):
        np.testing.assert_allclose(rec.spikes.unit(i), sp.unit(i), atol=1e-12)
    np.testing.assert_allclose(rec.force, force)
    # openhdemg counts samples from 0: the first discharge index of unit 1 is t * fs
    _, pulses, _ = read_emgfile(p)
    assert pulses[0][0] == round(sp.unit(0)[0] * fs)


def _gz(b: bytes) -> bytes:
    # mtime 0: the bytes, hence the test ids, are the same in every pytest-xdist worker
    return gzip.compress(b, mtime=0)


@pytest.mark.parametrize("content, problem", [
    (b"not json at all", "not JSON"),
    (_gz(b"[1, 2]"), "JSON object"),
    (_gz(json.dumps({"FSAMP": "2048"}).encode()), "MUPULSES"),
    (_gz(json.dumps({"FSAMP": "-1", "MUPULSES": "[[1]]"}).encode()), "FSAMP"),
    (_gz(json.dumps({"FSAMP": "2048", "MUPULSES": "[[1.5]]", "REF_SIGNAL":
                               json.dumps({"columns": [0], "index": [0], "data": [[0.0]]})}).encode()), "integer"),
    (_gz(json.dumps({"FSAMP": "2048", "MUPULSES": "[[1]]"}).encode()), "REF_SIGNAL"),
])
def test_bad_emgfiles_are_one_line_errors(tmp_path, content, problem):
    p = tmp_path / "bad.json"
    p.write_bytes(content)
    with pytest.raises(InputError) as e:
        load_recording(p)
    assert problem in str(e.value) and str(p) in str(e.value) and "\n" not in str(e.value)


def test_unknown_suffix_and_format(tmp_path):
    p = tmp_path / "x.txt"
    p.write_text("x")
    with pytest.raises(InputError, match="format"):
        load_recording(p)
    with pytest.raises(InputError, match="openhdemg-otb"):
        load_recording(p, fmt="otb")


def test_openhdemg_readers_without_the_extra_say_how_to_install(tmp_path, monkeypatch):
    real_import = builtins.__import__

    def no_openhdemg(name, *a, **k):
        if name.startswith("openhdemg"):
            raise ImportError(name)
        return real_import(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_openhdemg)
    p = tmp_path / "x.mat"
    p.write_bytes(b"")
    with pytest.raises(InputError, match=r"neuromech\[openhdemg\]"):
        load_recording(p, fmt="openhdemg-otb")


def test_an_otb_or_delsys_mat_read_as_auto_names_its_format(tmp_path, capsys):
    """A .mat in OTB+'s or Delsys's layout, read with format "auto" (our .mat reader), is refused
    in one line that names the format reading it; our own layout missing fsamp is not."""
    from scipy.io import savemat

    from neuromech.cli import main

    otb, delsys, ours = tmp_path / "otb.mat", tmp_path / "delsys.mat", tmp_path / "ours.mat"
    savemat(otb, {"Data": np.zeros((10, 2)), "SamplingFrequency": 2048.0, "Time": np.arange(10) / 2048.0,
                  "Description": np.array(["HD-sEMG", "force"], dtype=object)})
    savemat(delsys, {"Fs": np.full(2, 2000.0), "Data": np.zeros((2, 10)),
                     "Channels": np.array(["EMG 1", "Force"], dtype=object)})
    savemat(ours, {"MUPulses": np.array([[np.array([[5, 9]])]], dtype=object), "ref_signal": np.zeros((1, 10))})
    for p, fmt in ((otb, "openhdemg-otb"), (delsys, "openhdemg-delsys")):
        with pytest.raises(InputError) as e:
            load_recording(p)
        msg = str(e.value)
        assert "missing key 'fsamp'" in msg and f'input.format = "{fmt}"' in msg and f"--format {fmt}" in msg, msg
        assert "\n" not in msg
    assert "mus_directory" in str(pytest.raises(InputError, load_recording, delsys).value)
    assert "input.format" not in str(pytest.raises(InputError, load_recording, ours).value)
    cfg = tmp_path / "c.toml"   # the command line says the same, exit 2
    cfg.write_text(CFG.format(path=otb))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "f.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert 'input.format = "openhdemg-otb"' in err and len(err.splitlines()) == 1
    assert not (tmp_path / "f.csv").exists()


CFG = """
preset = "fusion_M1"
[input]
kind = "spike_trains"
path = "{path}"
[simulation]
duration_s = 2.5
"""


def test_config_takes_an_emgfile_and_simulate_writes_one(tmp_path):
    from neuromech.cli import main

    fs, dur = 2048.0, 2.5
    sp = _trains(fs)
    src = tmp_path / "in.json"
    save_emgfile(src, sp, fs, dur, force=np.zeros(int(dur * fs)))
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG.format(path=src.name))
    out, out_json = tmp_path / "f.csv", tmp_path / "trains.json"
    assert main(["simulate", str(cfg), "-o", str(out), "--emgfile", str(out_json)]) == 0
    rec = load_recording(out_json, unit_order=None)
    assert rec.fsamp_Hz == fs
    # the config placed the file's units by first discharge: the same set of trains comes back
    got = sorted(tuple(np.round(rec.spikes.unit(i) * fs).astype(int)) for i in range(rec.n_decomposed))
    want = sorted(tuple(np.round(sp.unit(i) * fs).astype(int)) for i in range(5))
    assert got == want
    # its force is the run's, on the emgfile's grid
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    t = np.arange(rec.force.size) / fs
    np.testing.assert_allclose(rec.force, np.interp(t, data[:, 0], data[:, 1]), atol=1e-6 * data[:, 1].max())
    assert rec.force.max() > 0.01


@pytest.mark.skipif(not (DATA / "TA_35_D.mat").exists(), reason="shared data absent")
def test_real_recording_as_emgfile_gives_the_same_force(tmp_path):
    from neuromech.io.loaders import load_decomposed_mat

    mat = load_decomposed_mat(DATA / "TA_35_D.mat")
    js = tmp_path / "TA_35_D.json"
    save_emgfile(js, mat.spikes, mat.fsamp_Hz, mat.duration_s, force=mat.force)
    rec = load_recording(js)
    assert rec.n_decomposed == mat.n_decomposed
    for i in range(mat.n_decomposed):
        np.testing.assert_allclose(rec.spikes.unit(i), mat.spikes.unit(i), atol=1e-9)
    np.testing.assert_array_equal(rec.force, mat.force)


@needs_openhdemg
def test_openhdemg_loads_our_emgfile_and_computes_rates(tmp_path):
    fs, dur = 2048.0, 2.5
    sp = _trains(fs)
    p = tmp_path / "ours.json"
    save_emgfile(p, sp, fs, dur, force=np.linspace(0, 1, int(dur * fs)))
    e = emg.emg_from_json(str(p))
    assert e["NUMBER_OF_MUS"] == 5 and e["FSAMP"] == fs
    for i in range(5):
        np.testing.assert_array_equal(np.asarray(e["MUPULSES"][i]), np.round(sp.unit(i) * fs).astype(int))
    assert e["BINARY_MUS_FIRING"].shape == (int(dur * fs), 5)
    assert int(e["BINARY_MUS_FIRING"].values.sum()) == 5 * 40
    # one of its analyses on our file: the discharge rate over the whole record
    dr = emg.compute_dr(emgfile=e, start_steady=200, end_steady=4000)   # no GUI selection
    assert np.all(np.isfinite(np.asarray(dr["DR_all"], dtype=float)))


@needs_openhdemg
def test_we_read_what_openhdemg_saves(tmp_path):
    e = emg.emg_from_samplefile()
    p = tmp_path / "theirs.json"
    emg.save_json_emgfile(e, str(p))
    fs, pulses, force = read_emgfile(p)
    assert fs == float(e["FSAMP"]) and len(pulses) == e["NUMBER_OF_MUS"]
    for a, b in zip(pulses, e["MUPULSES"]):
        np.testing.assert_array_equal(a, np.asarray(b, dtype=float))
    np.testing.assert_allclose(force, np.asarray(e["REF_SIGNAL"].iloc[:, 0], dtype=float))


@needs_openhdemg
def test_otb_file_through_openhdemgs_reader_runs_a_config(tmp_path):
    import os

    from neuromech.cli import main

    p = os.path.join(os.path.dirname(emg.__file__), "decomposed_test_files", "otb_testfile.mat")
    rec = load_recording(p, fmt="openhdemg-otb", unit_order=None)
    with pytest.raises(InputError, match='input.format = "openhdemg-otb"'):   # openhdemg's own OTB sample
        load_recording(p)
    theirs = emg.emg_from_samplefile()
    assert rec.n_decomposed == theirs["NUMBER_OF_MUS"]
    for i in range(rec.n_decomposed):   # openhdemg's 0-based samples -> our times
        np.testing.assert_allclose(rec.spikes.unit(i), np.asarray(theirs["MUPULSES"][i]) / theirs["FSAMP"])
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG.replace("duration_s = 2.5", "duration_s = 5.0").format(path=p)
                   .replace('[input]\n', '[input]\nformat = "openhdemg-otb"\n'))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "f.csv")]) == 0


def _delsys_files(tmp_path, fs=2000.0, dur=3.0):
    """A Delsys export as openhdemg's emg_from_delsys reads it (synthetic: no sample file ships):
    the raw .mat (Fs, Data channels x samples, Channels: 4 Galileo EMG pins and the load cell) and
    the decomposition's folder (*Firings*: one column of discharge times in s per unit, NaN-padded;
    *Stats*: Accuracy; *MUAPs*: MU_Num and 4 channels)."""
    from scipy.io import savemat

    rng = np.random.default_rng(1)
    n = int(dur * fs)
    force = 50.0 * np.interp(np.arange(n) / fs, [0, 0.5, 1.0, 2.0, 2.5, dur], [0, 0, 1, 1, 0, 0])   # a trapezoid
    data = np.vstack([rng.standard_normal((4, n)), force[None, :]])
    channels = np.array([f"Galileo sensor 1: EMG {k}" for k in range(1, 5)] + ["Trigno Load Cell 2: Force"],
                        dtype=object)
    raw = tmp_path / "raw.mat"
    savemat(raw, {"Fs": np.full(5, fs), "Data": data, "Channels": channels})   # Fs: one per channel
    mus = tmp_path / "decomposition"
    mus.mkdir()
    # trains a motor unit can fire (the commands refuse discharges under 2 ms apart): evenly spread,
    # jittered by up to 5 ms
    trains = [np.round((np.linspace(0.2, 2.8, k) + rng.uniform(-0.005, 0.005, k)) * fs) / fs for k in (30, 22, 41)]
    rows = max(t.size for t in trains)
    table = np.full((rows, len(trains)), np.nan)
    for j, t in enumerate(trains):
        table[:t.size, j] = t
    with open(mus / "s1_Firings.txt", "w") as f:
        f.write("\t".join(f"MU{j + 1}" for j in range(len(trains))) + "\n")
        for r in table:
            f.write("\t".join("nan" if np.isnan(v) else f"{v:.6f}" for v in r) + "\n")
    (mus / "s1_Stats.txt").write_text("MU_Num\tAccuracy\n" + "".join(f"{j + 1}\t0.9\n" for j in range(len(trains))))
    (mus / "s1_MUAPs.txt").write_text("MU_Num\tCh1\tCh2\tCh3\tCh4\n"
                                      + "".join(f"{j + 1}\t0.1\t0.2\t0.3\t0.4\n" for j in range(len(trains)) for _ in range(3)))
    return raw, mus, trains, force


@needs_openhdemg
def test_delsys_through_openhdemgs_reader_in_the_api_and_a_config(tmp_path):
    from neuromech.cli import main

    raw, mus, trains, force = _delsys_files(tmp_path)
    rec = load_recording(raw, fmt="openhdemg-delsys", mus_directory=mus, unit_order=None)
    assert rec.n_decomposed == 3
    for i, t in enumerate(trains):
        np.testing.assert_allclose(rec.spikes.unit(i), t, atol=1e-9)
    np.testing.assert_allclose(rec.force[:100], force[:100])
    cfg = tmp_path / "c.toml"
    cfg.write_text(CFG.format(path=raw).replace('[input]\n', '[input]\nformat = "openhdemg-delsys"\n'
                                                f'mus_directory = "{mus}"\n'))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "f.csv")]) == 0
    with pytest.raises(InputError, match="input.mus_directory"):
        load_recording(raw, fmt="openhdemg-delsys")
    with pytest.raises(InputError, match="input.mus_directory"):
        load_recording(raw, fmt="mat", mus_directory=mus)


def test_delsys_config_needs_its_folder_and_only_there(tmp_path, capsys):
    from neuromech.cli import main

    raw = tmp_path / "raw.mat"
    raw.write_bytes(b"")
    for extra, why in (('format = "openhdemg-delsys"\n', "missing"),
                       ('format = "openhdemg-delsys"\nmus_directory = "nowhere"\n', "not a folder"),
                       (f'mus_directory = "{tmp_path}"\n', "without")):
        cfg = tmp_path / "c.toml"
        cfg.write_text(CFG.format(path=raw).replace('[input]\n', '[input]\n' + extra))
        assert main(["simulate", str(cfg), "-o", str(tmp_path / "f.csv")]) == 2
        err = capsys.readouterr().err.strip()
        assert "input.mus_directory" in err and why in err and len(err.splitlines()) == 1


@needs_openhdemg
def test_real_data_commands_read_delsys_through_format(tmp_path, capsys):
    from neuromech.cli import main

    raw, mus, trains, _ = _delsys_files(tmp_path)
    out = tmp_path / "loo.csv"
    args = ["validate-units", str(raw), "--muscle", "tibialis_caillet", "-o", str(out),
            "--spikes", str(tmp_path / "s.csv"), "--format", "openhdemg-delsys"]
    assert main(args + ["--mus-directory", str(mus)]) == 0
    rows = out.read_text().splitlines()
    assert len(rows) == 1 + len(trains)
    capsys.readouterr()
    assert main(args) == 2                                    # the folder is required
    assert "--mus-directory" in capsys.readouterr().err
    assert main(args[:-2] + ["--mus-directory", str(mus)]) == 2   # and only with Delsys
    assert "--mus-directory" in capsys.readouterr().err


@needs_openhdemg
def test_estimate_drive_reads_delsys_through_format(tmp_path):
    from neuromech.cli import main

    raw, mus, _, _ = _delsys_files(tmp_path)
    out = tmp_path / "drive.csv"
    assert main(["estimate-drive", str(raw), "--format", "openhdemg-delsys", "--mus-directory", str(mus),
                 "--muscle", "tibialis_caillet", "--plateau-percent", "30", "-o", str(out)]) == 0
    assert out.read_text().splitlines()[0].startswith("time_s")


def test_the_same_trains_give_the_same_bytes(tmp_path, monkeypatch):
    """An emgfile's gzip header carries no file name and no time: two saves of the same trains, at
    different times and through different temporaries, are byte-identical."""
    import time as _time

    sp = SpikeTrains.from_lists([[0.1, 0.2, 0.35], [0.15, 0.4]])
    force = np.linspace(0.0, 1.0, 2048)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    save_emgfile(a, sp, 2048.0, 1.0, force=force)
    real = _time.time
    monkeypatch.setattr(_time, "time", lambda: real() + 3600.0)   # an hour later, as gzip sees it
    save_emgfile(b, sp, 2048.0, 1.0, force=force)
    assert a.read_bytes() == b.read_bytes()
    assert load_recording(b).n_decomposed == 2
