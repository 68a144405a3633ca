"""Simulation results: muscle-level time series, per type, optionally per unit; CSV and plots."""
from __future__ import annotations

import errno
import fcntl
import os
import stat
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError
from .parameters import TYPES

#: Most samples of one Result (a MemoryError when writing must not be how a typo shows: 1e7 samples
#: of the 12 hill columns failed inside to_csv).
MAX_SAMPLES = 5e6

#: Column order of the hill model's CSV (the CLI contract).
HILL_COLUMNS = ("time_s", "force_N", "tendon_force_N", "stiffness_N_per_m", "strain",
                "force_S_N", "force_FR_N", "force_FI_N", "force_FF_N",
                "active_fraction", "relaxing_fraction", "relaxed_fraction")
TWITCH_COLUMNS = ("time_s", "force_N", "force_S_N", "force_FR_N", "force_FI_N", "force_FF_N")
#: Added to the hill columns when fatigue is on (neuromech.fatigue): the fraction of the type's force
#: capacity lost, its units' fatigue f_i weighted by their fibre shares (0 = fresh).
FATIGUE_COLUMNS = tuple(f"fatigue_{t}" for t in TYPES)


class OutputSet:
    """The outputs of one command, as one set: every file is written to a temporary beside its
    target (:func:`atomic_write` while the set is active), and :meth:`commit` moves them all into
    place at the end; on failure (:meth:`discard`) the temporaries are removed and no target is
    touched. Use it through :func:`output_set`.

    The commit writes the streams first (a device or a pipe given as an output: its bytes were
    kept in a temporary file too, so a failure before the commit writes nothing to it), links
    every existing target to a backup, removes the old sidecars of the set's CSVs (``x.csv`` ->
    ``x.json``), renames the data files and then the sidecars. A failed rename (a full disk)
    puts the backups back: the old set stays whole. A kill during the commit (a few renames) can
    leave a new file without its sidecar (and ``.tmp-neuromech-*`` files), never a new CSV beside
    an old sidecar whose ``file_sha256`` no longer matches.
    """

    def __init__(self):
        self.staged: dict[str, str] = {}      # target (real path, or a stream as given) -> temporary
        self.streams: set[str] = set()        # targets that are devices or pipes
        self.order: list[str] = []

    def stage(self, path: str, suffix: str = "", stream: bool = False) -> str:
        """A fresh temporary for ``path`` (replacing one staged before for the same target)."""
        if path in self.staged:
            _unlink(self.staged.pop(path))
            self.order.remove(path)
        d = tempfile.gettempdir() if stream else os.path.dirname(path)
        if not stream:
            os.makedirs(d, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-neuromech-", suffix=suffix, dir=d)
        os.close(fd)
        self.staged[path] = tmp
        self.order.append(path)
        if stream:
            self.streams.add(path)
        return tmp

    def temporary(self, path: str | os.PathLike) -> str | None:
        """The staged temporary holding what ``path`` will be, or None."""
        p = os.fspath(path)
        for key in (p, os.path.realpath(p)):
            if key in self.staged:
                return self.staged[key]
        return None

    def commit(self) -> None:
        from .provenance import sidecar_path

        files = [p for p in self.order if p not in self.streams]
        names = {os.path.realpath(sidecar_path(p)) for p in files if p.lower().endswith(".csv")}
        sidecars = [p for p in files if p in names]
        backups: dict[str, str] = {}    # target -> a hard link to its old version (restored on failure)
        landed: list[str] = []
        current = None
        try:
            for current in self.order:
                if current in self.streams:
                    _copy_to_stream(self.staged[current], current)
            for current in files:
                if os.path.isfile(current):
                    backups[current] = _backup(current)
            for current in sidecars:      # a kill from here on leaves no sidecar of an older CSV
                if os.path.lexists(current):
                    os.unlink(current)
            for current in [q for q in files if q not in sidecars] + sidecars:
                os.chmod(self.staged[current], 0o666 & ~_umask())
                os.replace(self.staged[current], current)
                del self.staged[current]
                landed.append(current)
        except BaseException as e:
            for p in files:               # put the old set back: nothing of this one stays
                try:
                    if p in backups and backups[p]:
                        bak = backups.pop(p)
                        if os.path.exists(p) and os.path.samefile(p, bak):
                            os.unlink(bak)        # not replaced yet (a rename onto its own link does nothing)
                        else:
                            os.replace(bak, p)
                    elif p in landed:
                        os.unlink(p)
                except OSError:
                    pass
            if isinstance(e, OSError):
                e.filename = current if current is not None else e.filename
                e.neuromech_output = True
            raise
        finally:
            for bak in backups.values():
                if bak:
                    _unlink(bak)
            self.discard()

    def discard(self) -> None:
        for tmp in self.staged.values():
            _unlink(tmp)
        self.staged.clear()
        self.order.clear()
        self.streams.clear()


_ACTIVE: list[OutputSet] = []


@contextmanager
def output_set():
    """Make every :func:`atomic_write` in the block part of one :class:`OutputSet`: all of the
    block's files land at its end, or (an exception) none does. Nested blocks join the outer set.
    Every writing command of the CLI runs in one (``neuromech.cli.main``)."""
    if _ACTIVE:
        yield _ACTIVE[-1]
        return
    s = OutputSet()
    _ACTIVE.append(s)
    try:
        yield s
    except BaseException:
        s.discard()
        raise
    else:
        s.commit()
    finally:
        _ACTIVE.remove(s)
        s.discard()


def commit_outputs() -> None:
    """Commit the active :func:`output_set` now (a command, before its summary line: a failure
    to land the files is then its only line); outside one, nothing to do."""
    s = active_output_set()
    if s is not None:
        s.commit()


def active_output_set() -> OutputSet | None:
    return _ACTIVE[-1] if _ACTIVE else None


def staged_path(path: str | os.PathLike) -> str:
    """Where the bytes of the output ``path`` are now: its staged temporary inside an
    :func:`output_set`, else ``path`` itself (a sidecar hashes its CSV through this)."""
    s = active_output_set()
    tmp = s.temporary(path) if s is not None else None
    return tmp if tmp is not None else os.fspath(path)


def _backup(path: str) -> str:
    """A hard link to ``path`` beside it ("" where the file system has none: no restore then)."""
    for _ in range(100):
        bak = os.path.join(os.path.dirname(path), f".tmp-neuromech-old-{os.urandom(6).hex()}")
        try:
            os.link(path, bak)
            return bak
        except FileExistsError:
            continue
        except OSError:
            return ""
    return ""


def _unlink(p: str) -> None:
    try:
        os.unlink(p)
    except OSError:
        pass


def open_stream(path: str) -> int:
    """A file descriptor writing to the existing device or pipe ``path``, opened without blocking: a
    pipe with no reader is an error (ENXIO), not a wait forever. The descriptor is blocking again
    once open (a slow reader is waited for)."""
    fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
    try:
        flags = fcntl.fcntl(fd, fcntl.F_GETFL)
        fcntl.fcntl(fd, fcntl.F_SETFL, flags & ~os.O_NONBLOCK)
    except OSError:
        os.close(fd)
        raise
    return fd


#: Streams opened ahead (:func:`hold_stream`, by the output checks): path -> descriptor.
_HELD: dict[str, int] = {}


def hold_stream(path: str) -> None:
    """Open the existing device or pipe ``path`` now, without blocking (a pipe with no reader
    raises ENXIO) and keep it open for the write: closing a probe would end a named pipe's reader."""
    if path not in _HELD:
        _HELD[path] = open_stream(path)


def release_streams() -> None:
    """Close the streams :func:`hold_stream` opened that no write used."""
    while _HELD:
        _, fd = _HELD.popitem()
        try:
            os.close(fd)
        except OSError:
            pass


def _copy_to_stream(src: str, path: str) -> None:
    try:
        fd = _HELD.pop(path) if path in _HELD else open_stream(path)
    except OSError as e:
        if e.errno == errno.ENXIO:
            e.strerror = "a pipe with no reader"
        e.filename = path
        raise
    try:
        with open(src, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                view = memoryview(block)
                while view:
                    view = view[os.write(fd, view):]
    except OSError as e:
        e.filename = path
        raise
    finally:
        os.close(fd)


def atomic_write(path: str | os.PathLike, write, suffix: str = "") -> None:
    """Write ``path`` atomically: ``write(tmp_path)`` fills a temporary file beside it, which is then
    renamed over ``path`` (no half-written file on a crash). The file gets the mode a plain
    ``open`` would give (0666 less the umask), not mkstemp's 0600. Inside an :func:`output_set`,
    the rename waits for the set's commit.

    A symbolic link is followed (its target is replaced, the link stays); an existing device or
    pipe (``-o /dev/null``, ``/dev/stdout``) is written through (opened without blocking: a pipe
    with no reader is an error): a rename would replace the device node with a regular file.
    """
    path = os.fspath(path)
    if os.path.isdir(path):
        raise InputError("path", f"{path}: is a directory", "a file path")
    stream = os.path.exists(path) and not stat.S_ISREG(os.stat(path).st_mode)   # stat follows links
    s = active_output_set()
    if stream and s is None:
        tmp_fd, tmp = tempfile.mkstemp(prefix=".tmp-neuromech-", suffix=suffix)
        os.close(tmp_fd)
        try:
            write(tmp)
            _copy_to_stream(tmp, path)   # as given: /dev/stdout's real path (pipe:[N]) cannot be opened
        finally:
            _unlink(tmp)
        return
    if not stream:
        path = os.path.realpath(path)
    try:
        if s is not None:
            tmp = s.stage(path, suffix, stream)
        else:
            d = os.path.dirname(path)
            os.makedirs(d, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=suffix, dir=d)
            os.close(fd)
    except OSError as e:
        e.filename = path
        e.neuromech_output = True
        raise
    try:
        write(tmp)
        if s is None:
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
    except BaseException as e:
        if s is None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):
            if e.filename in (None, tmp):   # name the file meant (a full disk raises from write(), nameless)
                e.filename = path
            e.neuromech_output = True
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (:func:`atomic_write`)."""
    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)
    atomic_write(path, write)


def atomic_savefig(fig, path: str | os.PathLike, **kw) -> None:
    """``fig.savefig`` to ``path`` atomically (:func:`atomic_write`); the format from the suffix."""
    atomic_write(path, lambda tmp: fig.savefig(tmp, **kw), suffix=os.path.splitext(os.fspath(path))[1] or ".png")


def ripple_period(y: np.ndarray, min_cycles: int = 5, min_swing: float = 0.25) -> int | None:
    """Samples per cycle of ``y``'s oscillation (the median spacing of its upward crossings of the
    mid-range), or None when there is no ripple that hides the trace: fewer than ``min_cycles``
    crossings, or a median swing within a cycle below ``min_swing`` of ``y``'s range."""
    y = np.asarray(y, dtype=float)
    if y.size < 4 or not np.ptp(y) > 0:
        return None
    mid = 0.5 * (y.min() + y.max())
    up = np.flatnonzero((y[:-1] < mid) & (y[1:] >= mid))
    if up.size < min_cycles + 1:
        return None
    n = int(round(float(np.median(np.diff(up)))))
    if n < 2:
        return None
    from scipy.ndimage import maximum_filter1d, minimum_filter1d

    swing = maximum_filter1d(y, n, mode="nearest") - minimum_filter1d(y, n, mode="nearest")
    return n if float(np.median(swing)) >= min_swing * np.ptp(y) else None


def cycle_mean(y: np.ndarray, n: int) -> np.ndarray:
    """``y`` averaged over a centred window of ``n`` samples (one cycle of its ripple: the mean then
    carries none); the shape of ``y``."""
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(np.asarray(y, dtype=float), n, mode="nearest")


def finish_figure(fig, path: str | os.PathLike | None = None, dpi: int = 120):
    """Lay ``fig`` out; with ``path``, write it atomically and close it (every ``plot()`` ends here).
    Returns the figure."""
    fig.tight_layout()
    if path is not None:
        import matplotlib.pyplot as plt

        atomic_savefig(fig, path, dpi=dpi)
        plt.close(fig)
    return fig


@dataclass
class Result:
    """Time series of one simulation.

    ``series`` maps a column name (see :data:`HILL_COLUMNS` / :data:`TWITCH_COLUMNS`) to an array of
    shape (T,). ``per_unit`` (optional) maps a name (``"force_N"``, ``"stiffness_N_per_m"``) to an
    array (N, T). ``info`` holds run metadata (scheme, step, wall time, groups).
    """

    model: str
    series: dict[str, np.ndarray]
    per_unit: dict[str, np.ndarray] | None = None
    info: dict = field(default_factory=dict)

    @property
    def columns(self) -> tuple[str, ...]:
        if self.model != "hill":
            return TWITCH_COLUMNS
        return HILL_COLUMNS + FATIGUE_COLUMNS if FATIGUE_COLUMNS[0] in self.series else HILL_COLUMNS

    def __getitem__(self, key: str) -> np.ndarray:
        return self.series[key]

    @property
    def time_s(self) -> np.ndarray:
        return self.series["time_s"]

    @property
    def force_N(self) -> np.ndarray:
        return self.series["force_N"]

    def force_by_type(self) -> dict[str, np.ndarray]:
        return {t: self.series[f"force_{t}_N"] for t in TYPES}

    def to_array(self) -> np.ndarray:
        return np.column_stack([self.series[c] for c in self.columns])

    def column_info(self) -> list[dict]:
        """Each column's name, unit and meaning (:func:`neuromech.provenance.columns`)."""
        from .provenance import columns

        return columns(self.columns)

    def to_dataframe(self):
        """The columns (:attr:`columns`) as a pandas DataFrame (pandas: an optional dependency,
        imported here); ``df.attrs["units"]`` maps each column to its unit."""
        from .provenance import dataframe

        return dataframe({c: self.series[c] for c in self.columns}, self.column_info())

    def to_csv(self, path: str | os.PathLike, sidecar: bool = True, *, parameters=None,
               inputs: dict | None = None, extra: dict | None = None) -> None:
        """Write the columns with one header line (names with units), atomically; with
        ``sidecar``, then ``<stem>.json`` beside it (:mod:`neuromech.provenance`: version, command
        line, ``parameters``, the ``inputs`` files {name: path} with their SHA-256, the date, each
        column's unit and meaning, this run's :attr:`info` and ``extra``)."""
        row = ",".join(["%.10g"] * len(self.columns))
        body = "\n".join(row % tuple(r) for r in self.to_array().tolist())  # 2x faster than savetxt
        atomic_write_text(path, ",".join(self.columns) + "\n" + body + "\n")
        if sidecar:
            from .provenance import write_sidecar

            write_sidecar(path, self.column_info(), parameters=parameters, inputs=inputs,
                          extra={"model": self.model, "run": self.info, **(extra or {})})

    def window(self, t0: float, t1: float) -> "Result":
        m = (self.time_s >= t0) & (self.time_s <= t1)
        pu = None if self.per_unit is None else {k: v[:, m] for k, v in self.per_unit.items()}
        return Result(self.model, {k: v[m] for k, v in self.series.items()}, pu, dict(self.info))

    def plot(self, path: str | os.PathLike | None = None, title: str | None = None):
        """Force (total and per type, N) and, for the hill model, stiffness (N/m), strain and the
        fibre states (fractions); ``title`` (default: the model and what is shown) on top."""
        import matplotlib

        if path is not None:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        t = self.time_s
        fatigue = self.model == "hill" and FATIGUE_COLUMNS[0] in self.series
        rows = 1 if self.model == "twitch" else 4 + fatigue
        fig, axes = plt.subplots(rows, 1, figsize=(8, 2.2 * rows + 0.6), sharex=True, squeeze=False)
        axes = axes[:, 0]
        ax = axes[0]
        ax.plot(t, self.series["force_N"], "k", lw=1.2, label="muscle F_c" if self.model == "hill" else "muscle")
        if self.model == "hill":
            ax.plot(t, self.series["tendon_force_N"], "0.5", lw=0.8, ls="--", label="tendon F_e")
        for typ in TYPES:
            ax.plot(t, self.series[f"force_{typ}_N"], lw=0.8, label=f"type {typ}")
        ax.set_ylabel("force (N)")
        ax.legend(fontsize=7, ncol=3)
        if self.model == "hill":
            axes[1].plot(t, self.series["stiffness_N_per_m"], "C4", label="muscle stiffness k_c")
            axes[1].set_ylabel("k_c (N/m)")
            axes[2].plot(t, self.series["strain"], "C5", label="muscle strain eps_c")
            axes[2].set_ylabel("strain eps_c (1)")
            # under a stimulation train the fractions swing between 0 and 1 at every pulse, which a raw
            # trace draws as a solid block: then their mean over one cycle
            n = ripple_period(self.series["active_fraction"])
            for c, lab in (("active_fraction", "active"), ("relaxing_fraction", "relaxing"),
                           ("relaxed_fraction", "relaxed")):
                axes[3].plot(t, self.series[c] if n is None else cycle_mean(self.series[c], n), label=lab)
            axes[3].set_ylabel("fibre fraction (1)")
            if n is not None:
                dt = float(np.median(np.diff(t)))
                axes[3].set_title(f"fibre states, mean over each {1e3 * n * dt:.3g} ms cycle "
                                  "(within a cycle they swing with every pulse)", fontsize=8)
            axes[3].legend(fontsize=7)
        if fatigue:
            for typ in TYPES:
                axes[4].plot(t, self.series[f"fatigue_{typ}"], lw=0.9, label=f"type {typ}")
            axes[4].set_ylabel("fatigue, capacity lost (1)")
            axes[4].set_ylim(bottom=0.0)
            axes[4].legend(fontsize=7, ncol=4)
        axes[-1].set_xlabel("time (s)")
        axes[0].set_title(title or f"{self.model} model: muscle force, total and per type")
        return finish_figure(fig, path, dpi=120)
