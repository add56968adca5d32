"""What a plug-in adds to the report's figures (`Figures`), and whether a trial can be replayed
for one (`replayable`).

A task's `report_figures` and an observation model's draw their figures into the report's
figures folder: plots of the rows alone (`report.plots`), and figures that replay a trial
through the sweep's trial path (`report.replays`), which need PyBullet. Where a replay cannot
be made, the report says why in a note instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from tsmrpm_bench.engines import ENGINES, packages
from tsmrpm_bench.methods import METHODS


@dataclass(frozen=True)
class Figures:
    """A plug-in's part of the report's figures: each drawn one as ``(path, caption)``, and
    the notes on those it left out (and why)."""

    drawn: tuple[tuple[Path, str], ...] = ()
    notes: tuple[str, ...] = ()

    def __add__(self, other: Figures) -> Figures:
        return Figures(self.drawn + other.drawn, self.notes + other.notes)


def replays() -> ModuleType | None:
    """The module of the figures that replay a trial (`report.replays`); None where the
    simulator (PyBullet) is not installed, so that the report still writes its tables and the
    rows' figures."""
    try:
        from tsmrpm_bench.report import replays as module
    except ImportError as error:
        if (getattr(error, "name", None) or "").split(".")[0] not in packages():
            raise
        return None
    return module


def replayable(config, demo, trials, files: tuple[str, ...], shown: object = True) -> str:
    """Why no trial can be replayed for the figures `files` (the note the report writes
    instead), or "" where one can: with the run's config and demonstration, PyBullet, the
    rows' methods registered, and a trial to show (`shown`, None where there is none)."""
    if replays() is None:
        return (
            f"The figures that replay a trial ({', '.join(files)}) are left out: they need "
            "PyBullet, which is not installed here (`pip install 'tsmrpm[bench]'`)."
        )
    if config is None or demo is None:
        return "The trial figures need the run's run.json and demos/; this folder lacks them."
    if not ENGINES.get(config.simulation.engine).renders:
        return (
            f"The figures that replay a trial ({', '.join(files)}) are left out: the "
            f"{config.simulation.engine} engine's scene renders no images here."
        )
    if shown is None:
        return "No trial ran ok with every method, so no trial is shown."
    if unknown := sorted(set(trials["method"]) - set(METHODS.names())):
        return f"No trial is replayed: methods {', '.join(unknown)} are not registered."
    return ""
