"""The paper's studies (section 3 and figures 2-16), each a module with ``run(out_dir) -> dict``.

=============  =============================  ===========================================
name           module                         paper
=============  =============================  ===========================================
recruitment    :mod:`.recruitment`            Fig 2-3: voluntary raster, evoked pattern
calcium        :mod:`.calcium`                Fig 4: u(t) of each type after one AP
activation     :mod:`.activation`             Fig 5: alpha/beta/gamma fractions, 50 % MVC
fusion         :mod:`.fusion`                 Fig 7-9: tetani of M1/M2 at 5-100 Hz
twitch         :mod:`.twitch`                 Fig 10-11: the same with the twitch model
voluntary      :mod:`.voluntary`              Fig 12-14: 10-100 % MVC, hill vs twitch
fes-protocol   :mod:`.fes_protocol`           Fig 15-16: quadriceps, 8 trains, 0.4-3.15 mA
fatigue        :mod:`.fatigue`                not in the paper (docs/fatigue.md): Burke test,
                                              frequency, evoked vs voluntary, recovery
=============  =============================  ===========================================

Every study writes its PNG figures and a ``summary.json`` (numbers, the parameters used, wall
time, and a ``paper_findings`` block saying which of the paper's qualitative claims come out of
this implementation) into ``out_dir/<name>/``. Parameters are the presets' as they are: nothing is
tuned to reproduce the paper. The ``fatigue`` study is not the paper's: its checks are in a
``fatigue_findings`` block (also in the index of :func:`run_all`), never in ``paper_findings``, so
that the count of the paper's findings does not change.

>>> from neuromech.studies import run_study
>>> summary = run_study("calcium", "out")          # doctest: +SKIP
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from ..errors import InputError
from ..lazy import lazy_exports

if TYPE_CHECKING:  # at run time each loads on first use: the names and study_module import no numpy
    from .runner import run_all, run_study

STUDY_NAMES = ("recruitment", "calcium", "activation", "fusion", "twitch", "voluntary", "fes-protocol",
               "fatigue")

_MODULES = {name: name.replace("-", "_") for name in STUDY_NAMES}

__all__ = ["STUDY_NAMES", "run_study", "run_all", "study_module"]


def study_module(name: str):
    """The module implementing study ``name`` (see :data:`STUDY_NAMES`)."""
    if name not in _MODULES:
        raise InputError("study", f"unknown study {name!r}", ", ".join(STUDY_NAMES))
    return importlib.import_module(f"{__name__}.{_MODULES[name]}")


lazy_exports(__name__, {"run_study": "runner", "run_all": "runner"})
