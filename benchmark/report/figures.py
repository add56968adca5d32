"""What a plug-in adds to the report's figures (`Figures`), and whether a trial can be replayed
for one (`replayable`).

A task's `report_figures` and an observation model's draw their figures into the report's
figures folder: plots of the rows alone (`report.plots`), and figures that replay a trial
through the sweep's trial path (`report.replays`), which need the run's engine. Where a
replay cannot be made, the report says why in a note instead.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

from tsmrpm_bench.engines import ENGINES
from tsmrpm_bench.methods import METHODS


@dataclass(frozen=True)
class Figures:
    """A plug-in's part of the report's figures: each drawn one as ``(path, caption)``, and
    the notes on those it left out (and why)."""

    drawn: tuple[tuple[Path, str], ...] = ()
    notes: tuple[str, ...] = ()

    def __add__(self, other: Figures) -> Figures:
        return Figures(self.drawn + other.drawn, self.notes + other.notes)


def replays() -> ModuleType:
    """The module of the figures that replay a trial (`report.replays`), imported when a
    figure needs it; it opens the run's engine's scene only when it draws."""
    from tsmrpm_bench.report import replays as module

    return module


def replayable(config, demo, trials, files: tuple[str, ...], shown: object = True) -> str:
    """Why no trial can be replayed for the figures `files` (the note the report writes
    instead), or "" where one can: with the run's config and demonstration, its engine
    installed and rendering, the rows' methods registered, and a trial to show (`shown`, None
    where there is none)."""
    if config is None or demo is None:
        return "The trial figures need the run's run.json and demos/; this folder lacks them."
    engine = ENGINES.get(config.simulation.engine)
    if importlib.util.find_spec(engine.package) is None:
        return (
            f"The figures that replay a trial ({', '.join(files)}) are left out: they need "
            f"{engine.package}, the {engine.name} engine, which is not installed here."
        )
    if not engine.renders:
        return (
            f"The figures that replay a trial ({', '.join(files)}) are left out: the "
            f"{config.simulation.engine} engine's scene renders no images here."
        )
    if shown is None:
        return "No trial ran ok with every method, so no trial is shown."
    if unknown := sorted(set(trials["method"]) - set(METHODS.names())):
        return f"No trial is replayed: methods {', '.join(unknown)} are not registered."
    return ""
