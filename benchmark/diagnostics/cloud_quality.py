"""How often TPS-RPM lands the training rope on a point cloud of the test rope.

A camera sees a rope as a cloud: more points than the rope has nodes, unevenly dense, noisy,
with stretches hidden. Each family below samples such clouds around ropes whose nodes are
known, registers the training rope onto the cloud with `tsmrpm.tps_rpm`, and counts a
registration *good* when the warped training nodes land within 1 cm RMS of the test rope's
nodes and both ends within 1.5 cm. The families:

- ``even`` and ``uneven``: clouds of the grid's ropes (100 to 500 points, 1.5 mm of noise),
  spaced evenly along the rope, or at uniformly random places along it;
- ``occluded``: the even cloud with a 3 cm stretch of the rope missing;
- ``3d``: the grid's ropes lifted off the table by a random arch, and the training rope by its
  own, clouds of 60 to 300 points at random places with 1.5 mm of noise;
- ``3d-self``: a random 40 cm rope in 3D onto 60 exact points at random places along itself;
- ``helix``: a 30-node helix (radius 5 cm, two turns) onto 80 of its points, turned 30 degrees
  about its axis, with 2 mm of noise.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pandas as pd
from tsmrpm_bench.grid import PAPER_GRID, TRAINING_STATE

from tsmrpm import RPMConfig, tps_rpm

GOOD_RMS_M = 0.01
GOOD_END_M = 0.015
NOISE_M = 0.0015


@dataclass(frozen=True)
class Case:
    """One registration to judge: the source nodes, the cloud, and where the nodes truly went."""

    source: np.ndarray
    cloud: np.ndarray
    truth: np.ndarray


def along(nodes: np.ndarray, arc: np.ndarray) -> np.ndarray:
    """Points at arc lengths `arc` along the polyline through `nodes`."""
    lengths = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    cumulative = np.concatenate([[0.0], np.cumsum(lengths)])
    return np.column_stack(
        [np.interp(arc, cumulative, nodes[:, axis]) for axis in range(nodes.shape[1])]
    )


def rope_length(nodes: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum())


def _grid_rope(rng: np.random.Generator) -> np.ndarray:
    return PAPER_GRID.state(int(rng.integers(len(PAPER_GRID)))).nodes()


def _arch(nodes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The rope lifted off the table by half a sine of random height (1 to 4 cm) and phase."""
    arc = np.linspace(0.0, np.pi, len(nodes)) + rng.uniform(-0.5, 0.5)
    return np.column_stack([nodes, rng.uniform(0.01, 0.04) * np.abs(np.sin(arc))])


def _noisy(points: np.ndarray, rng: np.random.Generator, std: float) -> np.ndarray:
    return points + rng.normal(0.0, std, points.shape)


def even(rng: np.random.Generator) -> Case:
    truth = _grid_rope(rng)
    arc = np.linspace(0.0, rope_length(truth), int(rng.integers(100, 501)))
    return Case(TRAINING_STATE.nodes(), _noisy(along(truth, arc), rng, NOISE_M), truth)


def uneven(rng: np.random.Generator) -> Case:
    truth = _grid_rope(rng)
    arc = rng.uniform(0.0, rope_length(truth), int(rng.integers(100, 501)))
    return Case(TRAINING_STATE.nodes(), _noisy(along(truth, arc), rng, NOISE_M), truth)


def occluded(rng: np.random.Generator) -> Case:
    truth = _grid_rope(rng)
    length = rope_length(truth)
    arc = np.linspace(0.0, length, int(rng.integers(100, 501)))
    hidden = rng.uniform(0.03, length - 0.06)  # the stretch [hidden, hidden + 3 cm]
    arc = arc[(arc < hidden) | (arc > hidden + 0.03)]
    return Case(TRAINING_STATE.nodes(), _noisy(along(truth, arc), rng, NOISE_M), truth)


def three_d(rng: np.random.Generator) -> Case:
    truth = _arch(_grid_rope(rng), rng)
    source = _arch(TRAINING_STATE.nodes(), rng)
    arc = rng.uniform(0.0, rope_length(truth), int(rng.integers(60, 301)))
    return Case(source, _noisy(along(truth, arc), rng, NOISE_M), truth)


def random_rope_3d(rng: np.random.Generator, nodes: int = 21, length: float = 0.4) -> np.ndarray:
    """A smooth random rope in 3D: segment directions a slowly turning random walk."""
    steps = np.cumsum(rng.normal(0.0, 0.35, (nodes - 1, 3)), axis=0) + [1.0, 0.0, 0.0]
    steps /= np.linalg.norm(steps, axis=1, keepdims=True)
    return np.vstack([np.zeros(3), np.cumsum(steps * length / (nodes - 1), axis=0)])


def three_d_self(rng: np.random.Generator) -> Case:
    rope = random_rope_3d(rng)
    cloud = along(rope, rng.uniform(0.0, rope_length(rope), 60))
    return Case(rope, cloud, rope)


def helix(rng: np.random.Generator) -> Case:
    turns = np.linspace(0.0, 4 * np.pi, 30)
    rope = np.column_stack([0.05 * np.cos(turns), 0.05 * np.sin(turns), 0.02 * turns])
    angle = np.radians(30.0)
    turn = np.array(
        [[np.cos(angle), -np.sin(angle), 0.0], [np.sin(angle), np.cos(angle), 0.0], [0, 0, 1]]
    )
    truth = rope @ turn.T
    cloud = along(truth, rng.uniform(0.0, rope_length(truth), 80))
    return Case(rope, _noisy(cloud, rng, 0.002), truth)


FAMILIES: dict[str, Callable[[np.random.Generator], Case]] = {
    "even": even,
    "uneven": uneven,
    "occluded": occluded,
    "3d": three_d,
    "3d-self": three_d_self,
    "helix": helix,
}


def judge(case: Case, config: RPMConfig = RPMConfig()) -> dict:
    """The registration's errors against the truth, and whether it is good."""
    warped = tps_rpm(case.source, case.cloud, config).transform(case.source)
    errors = np.linalg.norm(warped - case.truth, axis=1)
    rms = float(np.sqrt(np.mean(errors**2)))
    ends = float(max(errors[0], errors[-1]))
    return {
        "points": len(case.cloud),
        "rms_m": rms,
        "ends_m": ends,
        "good": rms <= GOOD_RMS_M and ends <= GOOD_END_M,
    }


def measure(
    families: list[str], cases: int = 100, seed: int = 0, config: RPMConfig = RPMConfig()
) -> pd.DataFrame:
    """`cases` seeded cases of each family, one row each; case k of a family draws from the
    seed (seed, family index, k), so a row does not depend on the other families."""
    unknown = set(families) - set(FAMILIES)
    if unknown:
        raise ValueError(f"Expected `families` among {sorted(FAMILIES)}, got {sorted(unknown)}.")
    rows = []
    for family in families:
        index = list(FAMILIES).index(family)
        for case in range(cases):
            rng = np.random.default_rng([seed, index, case])
            rows.append({"family": family, "case": case, **judge(FAMILIES[family](rng), config)})
    return pd.DataFrame(rows)


def summarize(rows: pd.DataFrame) -> pd.DataFrame:
    """Good rate and error quantiles per family."""
    return rows.groupby("family", sort=False).agg(
        cases=("good", "size"),
        good=("good", "mean"),
        median_rms_m=("rms_m", "median"),
        worst_rms_m=("rms_m", "max"),
        median_ends_m=("ends_m", "median"),
    )
