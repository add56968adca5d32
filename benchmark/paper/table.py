"""The paper's Table I, and a run's conditions against the paper's (`PAPER`): the reference
the report sets a run of the paper's tasks beside.

The paper's rows go into a run's table only where the run's conditions are the paper's:
its task, exact observations of the rope's nodes, its grid's states (a subset of them), its
registration, methods, simulation and demonstration; otherwise the table's note says why
they are left out.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import TypedDict

import numpy as np
from tsmrpm_bench.methods import method_label
from tsmrpm_bench.statistics import wilson_interval


class PaperFigures(TypedDict):
    """A method's row of the paper's Table I: (mean, std) of the registration time (s) and of
    the distortion (m^2), and the count of overstretched trials."""

    registration_s: tuple[float, float]
    distortion: tuple[float, float]
    overstretched: int


# Table I of the paper: 7350 trials per method. Its distortion is the objective of Eq. (1)
# with the plain algorithm, so it sits beside our `paper_distortion_m2`.
PAPER_TABLE: dict[str, PaperFigures] = {
    "tps-rpm": {
        "registration_s": (0.2735, 0.0093),
        "distortion": (2.915e-5, 1.955e-5),
        "overstretched": 3968,
    },
    "tsm-rpm": {
        "registration_s": (0.2763, 0.0094),
        "distortion": (0.081e-5, 0.261e-5),
        "overstretched": 0,
    },
}
PAPER_TRIALS = 7350
# The paper's run: a config's defaults (configs/paper.toml sets them too).
TASK = "straighten"
METHODS = ("tps-rpm", "tsm-rpm")
PAPER_METHODS = tuple(PAPER_TABLE)
TABLE_NOTE = (
    "Rates are the share of a method's trials with a 95% Wilson interval in brackets and the "
    "count in parentheses; mean ± sd is the mean and one standard deviation over the trials "
    "that ran ok; median [IQR] gives the quartiles. Distortion is the objective of Eq. (1) "
    "registering the demonstration's final shape onto the trial's (root frames, 1e-5 m^2): "
    "ours with the run's registration settings, the paper's measure with the plain algorithm "
    "(no affine regularisation, one start), the measure the paper's row uses."
)
# A sweep's distortion measures with the first listed registration settings (config.py).
SWEPT_MEASURE = (
    "ours with the run's registration settings",
    "ours with the first listed of the run's swept registration settings (one measure across "
    "the sweep)",
)


def paper_config():
    """configs/paper.toml, the config of the paper's Table I."""
    from tsmrpm_bench import configs
    from tsmrpm_bench.config import load_config

    return load_config(Path(configs.__file__).parent / "paper.toml")


@dataclasses.dataclass(frozen=True)
class PaperReference:
    """The paper's Table I as a run's reference (a task's `reference`): its config, its rows,
    what its table's figures are, and why its rows do not apply to a run."""

    file: str = "configs/paper.toml"
    states: int = PAPER_TRIALS  # the states its rows are over
    rows_name: str = "the paper's rows"
    grid_name: str = "the paper's grid"

    def config(self):
        return paper_config()

    def table_note(self, swept_registration: bool) -> str:
        """What the figures of a table beside the paper's are."""
        return TABLE_NOTE.replace(*SWEPT_MEASURE) if swept_registration else TABLE_NOTE

    def without_run_json(self, task: str) -> str:
        """Why its rows are left out of a folder with no run.json."""
        if task != self.config().task:
            return f"the paper's Table I is of the {self.config().task} task, not {task}"
        return "the folder has no run.json to say how the run ran"

    def rows(self, methods) -> list[dict]:
        """The paper's rows of those of `methods` it has, as the report's table holds rows."""
        rows = []
        for method, paper in PAPER_TABLE.items():
            if method not in methods:
                continue
            low, high = wilson_interval(paper["overstretched"], PAPER_TRIALS)
            rows.append(
                {
                    "method": method,
                    "label": method_label(method),
                    "source": "paper",
                    "n": PAPER_TRIALS,
                    "states_of_grid": f"{PAPER_TRIALS} of {PAPER_TRIALS}",
                    "registration_ms_mean": round(1e3 * paper["registration_s"][0], 9),
                    "registration_ms_std": round(1e3 * paper["registration_s"][1], 9),
                    "paper_distortion_m2_mean": paper["distortion"][0],
                    "paper_distortion_m2_std": paper["distortion"][1],
                    "overstretched": paper["overstretched"],
                    "overstretched_rate": paper["overstretched"] / PAPER_TRIALS,
                    "overstretched_low": low,
                    "overstretched_high": high,
                }
            )
        return rows

    def left_out(self, config, methods) -> list[str]:
        """Why the run's conditions are not those of the paper's Table I (none where they
        are), for a run of `config` whose rows hold `methods`."""
        paper = self.config()
        reasons = self._conditions(config, paper) if config.task == paper.task else [
            f"the paper's Table I is of the {paper.task} task, not {config.task}"
        ]  # fmt: skip
        if not set(PAPER_METHODS) & set(methods):
            reasons.append(f"it runs neither {' nor '.join(map(method_label, PAPER_METHODS))}")
        return reasons

    def _conditions(self, config, paper) -> list[str]:
        """How the run's conditions differ from the paper's, for a run of its task."""
        from tsmrpm_bench.report.conditions import changed_method_settings

        reasons = []
        swept = {key.split(".", 1)[0] for key, _ in config.sweep}
        if config.observation != paper.observation or "observation" in swept:
            reasons.append("its observations are not the paper's exact rope nodes")
        if not _states_within(config.grid, paper.grid):
            reasons.append("its grid has states outside the paper's")
        if config.registration != paper.registration or "registration" in swept:
            reasons.append("its registration settings are not the paper's")
        changed = [
            name
            for name in PAPER_METHODS
            if name in config.methods
            and (
                changed_method_settings(config, name)
                or any(key.startswith(f"methods.{name}.") for key, _ in config.sweep)
            )
        ]
        if changed:
            reasons.append(
                f"its {' and '.join(map(method_label, changed))} settings are not the paper's"
            )
        if config.simulation != paper.simulation:
            reasons.append("its simulation settings are not the paper's")
        if config.demo_frames != paper.demo_frames:
            reasons.append(
                f"its demonstration has {config.demo_frames} frames, not {paper.demo_frames}"
            )
        return reasons


def _states_within(grid, paper_grid) -> bool:
    """Whether every state of `grid` is a state of `paper_grid` (each axis a subset)."""
    return all(
        all(np.isclose(value, getattr(paper_grid, axis.name)).any() for value in values)
        for axis in dataclasses.fields(grid)
        for values in [getattr(grid, axis.name)]
    )


PAPER = PaperReference()
