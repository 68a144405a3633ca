"""The ``neuromech`` command.

    neuromech simulate CONFIG.toml -o OUT.csv [--model hill|twitch] [--set KEY=VALUE ...] [--plot FIG.png]
                       [--solver kernel|cvodes|idas|collocation] [--force]
    neuromech presets [--keys] [--show NAME]
    neuromech reproduce STUDY --out DIR
    neuromech --version

User errors (bad config, parameters, input files, output path) print one line
``neuromech: error: <field>: <problem> (allowed: ...)`` to stderr and exit with code 2, before
anything is written; a failed simulation exits with code 1. No traceback for either. Outputs may
name folders that do not exist: they are created, and the summary line on stderr names them
(``(created folder out/new)``).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Sequence

from ..errors import InputError, SolverError
from ..version import __version__
from .outputs import (DISK_FULL, check_distinct_outputs, check_output, check_output_dir, check_plot_format,
                      commit_outputs, disk_full_message, forget_new_folders, new_folders_note)

PROG = "neuromech"


class _UsageError(Exception):
    """argparse's complaint, turned into an exception so that main() can print one line."""


class HelpFormatter(argparse.HelpFormatter):
    """The help of every command and subcommand (set once, in :class:`_Parser`): each option that
    takes a value and has a default ends with ``(default: X)``, once (a help that already says its
    default gets no second one); descriptions are %-formatted like
    help strings, so ``%%`` prints as ``%`` in both."""

    def _get_help_string(self, action):
        text = action.help or ""
        if (action.option_strings and action.nargs != 0 and "%(default)" not in text and "(default:" not in text
                and action.default not in (None, argparse.SUPPRESS)):
            text += (" " if text else "") + "(default: %(default)s)"
        return text

    def _format_text(self, text):
        if "%" in text:
            text = text % dict(prog=self._prog)
        return super()._format_text(text)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):  # subparsers are _Parser too: one formatter for every command
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # argparse would print the usage block and sys.exit(2)
        raise _UsageError(f"{message} (see `{self.prog} --help`)")


def _error(message: str) -> None:
    # one physical line whatever the message holds (paths with newlines, nested errors)
    print(f"{PROG}: error: {' '.join(str(message).split())}", file=sys.stderr)


# ----------------------------------------------------------------------------- commands

def _cmd_simulate(args) -> int:
    from .config import MODELS, config_input_files, load_config

    out = check_output(args.output, "-o")
    plot = None
    if args.plot is not None:
        plot = check_output(args.plot, "--plot")
        if plot.resolve() == out.resolve():
            raise InputError("--plot", f"{args.plot}: same file as -o", "another path")
        check_plot_format(plot)
    if args.model is not None and args.model not in MODELS:
        raise InputError("--model", f"unknown model {args.model!r}", ", ".join(MODELS))
    from ..engine.integrators import SOLVERS

    if args.solver is not None and args.solver not in SOLVERS:
        raise InputError("--solver", f"unknown solver {args.solver!r}", ", ".join(SOLVERS))
    if args.force and args.solver == "kernel":
        raise InputError("--force", "lifts the CasADi solvers' size limit; the kernel has none",
                         "with --solver " + "|".join(SOLVERS[1:]))
    emg = None
    if args.emgfile is not None:
        emg = check_output(args.emgfile, "--emgfile")

    # never overwrite an input: the config, its input files and parameter file (before any work)
    check_distinct_outputs({"-o": out, "--plot": plot, "--emgfile": emg},
                           {"CONFIG": args.config, **config_input_files(args.config, args.set or ())})
    inputs = {"CONFIG": args.config, **config_input_files(args.config, args.set or ())}
    t0 = time.perf_counter()
    cfg = load_config(args.config, args.set or ())
    if args.force and args.solver is None and cfg.simulation.solver == "kernel":
        raise InputError("--force", "lifts the CasADi solvers' size limit; the kernel has none",
                         "with --solver " + "|".join(SOLVERS[1:]) + " (or simulation.solver)")
    if emg is not None:   # its size from the config's trains, before the run
        _check_run_emgfile(cfg)
    if cfg.joint is not None and (emg is not None or args.force):
        raise InputError("--emgfile" if emg is not None else "--force", "not with a [joint] config",
                         "leave it out (a joint run writes its CSV and figure)")
    result = cfg.run(args.model, args.solver, None if cfg.joint is not None else ({"force": True} if args.force else None))
    wall = time.perf_counter() - t0
    if cfg.joint is not None:
        return _finish_joint(args, cfg, result, out, plot, inputs, wall)

    # one output set (neuromech.cli.main): the CSV, its sidecar, the plot and the emgfile land together
    if plot is not None:
        result.plot(plot, title=f"{cfg.params.name}: {cfg.description}" if cfg.description else cfg.params.name)
    result.to_csv(out, parameters=cfg.params, inputs=inputs,
                  extra={"preset": cfg.params.name, "description": cfg.description})
    if emg is not None:
        _save_run_emgfile(emg, cfg, result)
    commit_outputs()   # before the summary line: a failure to land the files is the only line

    muscle, spikes = cfg.build()
    f = result.force_N
    j = int(f.argmax()) if f.size else 0
    groups = result.info.get("n_groups")
    solver = f" ({result.info['solver']})" if "solver" in result.info else ""
    print(f"{PROG}: {result.model} model{solver}, {cfg.simulation.duration_s:g} s of {cfg.params.name}: "
          f"{muscle.n_units} units, {groups if groups is not None else 'n/a'} groups, "
          f"{spikes.times.size} spikes; wall {wall:.2f} s; peak force {f[j]:.4g} N at "
          f"{result.time_s[j]:.3f} s -> {out}" + (f", {plot}" if plot else "") + (f", {emg}" if emg else "")
          + new_folders_note(), file=sys.stderr)
    return 0


def _finish_joint(args, cfg, result, out, plot, inputs, wall: float) -> int:
    """The outputs and summary line of a run on a skeleton (``[joint]``)."""
    if plot is not None:
        result.plot(plot, title=f"{cfg.params.name}: {cfg.description}" if cfg.description else cfg.params.name)
    result.to_csv(out, parameters=cfg.params, inputs=inputs,
                  extra={"preset": cfg.params.name, "description": cfg.description})
    commit_outputs()
    print(f"{PROG}: joint ({result.info['solver']}, {result.info['skeleton']}), {cfg.simulation.duration_s:g} s: "
          f"{result.summary()}; wall {wall:.2f} s -> {out}" + (f", {plot}" if plot else "") + new_folders_note(),
          file=sys.stderr)
    return 0


#: Sampling frequency of an emgfile written from a run without a recording (HD-sEMG's usual), Hz.
EMGFILE_FSAMP_HZ = 2048.0


def _check_run_emgfile(cfg) -> None:
    """The emgfile of ``cfg``'s run fits :func:`neuromech.limits.check_emgfile_size` (samples at its
    fsamp x units that discharge)."""
    from ..limits import check_emgfile_size

    _, spikes = cfg.build()
    fs = cfg.recording.fsamp_Hz if cfg.recording is not None else EMGFILE_FSAMP_HZ
    units = int((spikes.counts() > 0).sum())
    check_emgfile_size("--emgfile", round(float(cfg.simulation.duration_s) * fs), units)


def _save_run_emgfile(path: Path, cfg, result) -> None:
    """The run's trains and force (N, resampled on the emgfile's grid) as an openhdemg emgfile."""
    import numpy as np

    from ..io.emgfile import save_emgfile

    _, spikes = cfg.build()
    fs = cfg.recording.fsamp_Hz if cfg.recording is not None else EMGFILE_FSAMP_HZ
    duration = float(cfg.simulation.duration_s)
    n = int(round(duration * fs))
    force = np.interp(np.arange(n) / fs, result.time_s, result.force_N)
    save_emgfile(path, spikes, fs, duration, force=force, source_name=f"neuromech {cfg.params.name}")


def _cmd_presets(args) -> int:
    from ..parameters import SCHEMA, SUBMUSCLE_SCHEMA, list_presets, load_preset, preset_description

    shown = False
    if args.keys:
        rows = [(key, fld.allowed(), fld.doc) for key, fld in SCHEMA.items()]
        rows += [("anatomy.submuscles[]." + key, fld.allowed(), "sub-muscle entry")
                 for key, fld in SUBMUSCLE_SCHEMA.items()]
        w, wa = (max(len(r[j]) for r in rows) + 1 for j in (0, 1))
        for key, allowed, doc in rows:
            print(f"{key:<{w}} {allowed:<{wa}} {doc}".rstrip())
        shown = True
    if args.show is not None:
        from ..engine.maximal import maximal_voluntary_force
        from .config import dump_parameters

        p = load_preset(args.show)
        print(f"# preset {args.show}: _base.toml merged with {args.show}.toml "
              f"(usable as preset_file)")
        print(f"# its maximal voluntary force (MVC: the model's force at full excitation, neuromech.engine.maximal): "
              f"{maximal_voluntary_force(p):.1f} N; mechanics.F_max_N is the sum of the units' maximal forces")
        sys.stdout.write(dump_parameters(p))
        shown = True
    if not shown:
        names = list_presets()
        w = max(len(n) for n in names) + 2
        for n in names:
            print(f"{n:<{w}} {preset_description(n)}")
    return 0


def _cmd_reproduce(args) -> int:
    try:
        from .. import studies  # written separately; imported only when asked for
    except ModuleNotFoundError as e:
        if e.name != "neuromech.studies":
            raise
        raise InputError("STUDY", "the paper studies are not installed (no neuromech.studies)") from None
    names = tuple(studies.STUDY_NAMES)
    if args.study not in names + ("all",):
        raise InputError("STUDY", f"unknown study {args.study!r}", ", ".join(names + ("all",)))
    out = check_output_dir(args.out, "--out")
    t0 = time.perf_counter()
    try:
        if args.study == "all" and hasattr(studies, "run_all"):
            studies.run_all(out)  # runs every study and writes the index out/summary.json
        else:
            for name in names if args.study == "all" else (args.study,):
                t1 = time.perf_counter()
                studies.run_study(name, out)
                print(f"{PROG}: study {name} done in {time.perf_counter() - t1:.1f} s -> {out / name}"
                      + (new_folders_note() if args.study != "all" else ""), file=sys.stderr)
    except RuntimeError as e:  # run_all: some studies failed (the others' results are written)
        _error(str(e))
        return 1
    if args.study == "all":
        print(f"{PROG}: all studies done in {time.perf_counter() - t0:.1f} s -> {out}{new_folders_note()}",
              file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------- parser

BUILTIN_COMMANDS = ("simulate", "presets", "reproduce")


def _studies_help() -> str:
    try:
        from ..studies import STUDY_NAMES  # the package alone: no study module, no numpy
    except ImportError:   # `reproduce` itself says why
        return "a study of the paper (none installed here)"
    return "one of " + ", ".join(STUDY_NAMES) + ", or all (every study, and DIR/summary.json)"


def build_parser(plugins: bool | str = True) -> argparse.ArgumentParser:
    """The command line's parser: the built-in commands, and the commands of the packages built on
    neuromech (``plugins``: True, all of them; a command's name, that one alone when it is one of
    them, else all; False, none)."""
    p = _Parser(prog=PROG, description="Motor-unit-scale multiscale Hill-type muscle model.")
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("simulate", help="simulate a config, write the force CSV",
                       description="Simulate CONFIG.toml and write the time series to OUT.csv.")
    s.add_argument("config", metavar="CONFIG.toml")
    s.add_argument("-o", "--output", required=True, metavar="OUT.csv")
    s.add_argument("--model", metavar="hill|twitch", help="override simulation.model (default: the config's, else hill)")
    s.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a config key (input.*, simulation.*, preset, preset_file) or a "
                        "parameter (e.g. mechanics.F_max_N=350); repeatable; values are TOML")
    s.add_argument("--plot", metavar="FIG.png", help="also save a figure")
    s.add_argument("--solver", metavar="kernel|cvodes|idas|collocation",
                   help="the hill model's integrator: the compiled fixed-step kernel, or one of "
                        "CasADi's (small muscles or lumped pools; docs/solvers.md); overrides "
                        "simulation.solver (default: the config's, else kernel)")
    s.add_argument("--force", action="store_true",
                   help="run a CasADi solver past its size limit (groups, estimated time)")
    s.add_argument("--emgfile", metavar="TRAINS.json",
                   help="also save the run's spike trains (decomposed, reconstructed or simulated) and its force "
                        "as an openhdemg emgfile (neuromech.io.emgfile), at the recording's fsamp, else 2048 Hz")
    s.set_defaults(func=_cmd_simulate)

    r = sub.add_parser("presets", help="list presets and parameter keys",
                       description="List the bundled presets, the parameter keys, or one preset.")
    r.add_argument("--keys", action="store_true", help="every parameter key, its allowed range and doc")
    r.add_argument("--show", metavar="NAME", help="print the merged preset NAME as TOML")
    r.set_defaults(func=_cmd_presets)

    q = sub.add_parser("reproduce", help="rerun a study of the paper",
                       description="Rerun one study of the paper (or all) into DIR: its figures and "
                                   "summary.json go to DIR/STUDY/.")
    q.add_argument("study", metavar="STUDY", help=_studies_help())
    q.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    q.set_defaults(func=_cmd_reproduce)

    # Commands of the packages built on neuromech (ocp: design-fes; estimation: estimate-drive,
    # identify) register themselves through the entry-point group "neuromech.commands", so that
    # neuromech never imports them: each entry point is a function register(subparsers).
    eps = _command_plugins() if plugins else []
    if isinstance(plugins, str) and any(ep.name == plugins for ep in eps):
        eps = [ep for ep in eps if ep.name == plugins]   # the others' modules are not imported
    for ep in eps:
        try:
            ep.load()(sub)
        except ImportError:  # a plugin whose dependencies are missing: its command is simply absent
            continue
    return p


def _command_plugins():
    from importlib.metadata import entry_points

    return sorted(entry_points(group="neuromech.commands"), key=lambda e: e.name)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    forget_new_folders()
    from ..io.provenance import set_command_line

    set_command_line([PROG, *argv])   # what every CSV's sidecar reports
    # the entry-point scan costs ~50 ms: skip it when a built-in command is asked for; a plugin's
    # command loads that plugin alone
    if argv and argv[0] in BUILTIN_COMMANDS:
        parser = build_parser(plugins=False)
    else:
        parser = build_parser(plugins=argv[0] if argv and not argv[0].startswith("-") else True)
    try:
        args = parser.parse_args(argv)
    except _UsageError as e:
        _error(str(e))
        return 2
    except SystemExit as e:  # --help, --version
        return int(e.code or 0)
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    import warnings

    from ..errors import NeuromechWarning

    plain = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):   # ours: one line, no source
        if issubclass(category, NeuromechWarning):
            print(f"neuromech: warning: {message}", file=sys.stderr)
        else:
            plain(message, category, filename, lineno, file, line)

    from ..io.atomic import output_set, release_streams

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", NeuromechWarning)
            warnings.showwarning = show
            if args.command in UNSET_COMMANDS:
                code = args.func(args)
                sys.stdout.flush()   # here, not at exit: a reader that left is a BrokenPipeError caught below
                return code
            with output_set() as outputs:   # the command's files land together at the end, or none does
                rc = args.func(args)
                if rc != 0:
                    outputs.discard()
            sys.stdout.flush()
            return rc
    except InputError as e:
        _error(str(e))
        return 2
    except (SolverError, FloatingPointError) as e:
        msg = str(e)    # the API's messages name their command: said once
        _error(f"{args.command} failed: {msg.removeprefix(f'{args.command}: ')}")
        return 1
    except BrokenPipeError:  # `neuromech presets | head`: the reader left; nothing more to say
        _quiet_stdout()
        return 0
    except OSError as e:
        if e.errno in DISK_FULL:
            _error(f"{args.command} failed: {disk_full_message(e)}; {_nothing_written(args)}")
            return 1
        if getattr(e, "neuromech_output", False):   # an output that could not be written (EIO, EACCES, ...)
            _error(f"{args.command} failed: {e.filename}: cannot write ({e.strerror or e}); {_nothing_written(args)}")
            return 1
        raise
    except KeyboardInterrupt:
        _error("interrupted")
        return 130
    finally:
        release_streams()


#: Commands that do not run in one output set: ``study`` keeps each part file as it is written
#: (``--resume`` continues from them), ``reproduce`` each study's folder; ``presets`` writes none.
UNSET_COMMANDS = ("study", "reproduce", "presets")


def _nothing_written(args) -> str:
    return ("the files already written stay whole" if args.command in UNSET_COMMANDS
            else "nothing was written")


def _quiet_stdout() -> None:
    """Point stdout at /dev/null: what is still buffered for the pipe whose reader left would
    raise BrokenPipeError again when Python flushes it at exit."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):   # not a file (redirected in-process)
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, fd)
        os.close(null)
    except OSError:
        pass

