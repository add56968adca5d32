"""Version 0's interface of the environments (deprecated; 0.8 removes it): the Box action
of `ACTION_FIELDS`, the observation without the grippers, the sweep's rules and
`max_waypoints`, over a `-v1` environment, with a DeprecationWarning naming its id."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from tsmrpm_bench.config import BenchConfig
from tsmrpm_bench.envs.rope_env import ArmCommand, Command, RopeEnv, plain, positive_int
from tsmrpm_bench.envs.spaces import MAX_YAW_RAD, Workspace
from tsmrpm_bench.sim.arm import REACH_M, SHOULDER_HEIGHT_M
from tsmrpm_bench.sim.config import SimConfig

ACTION_FIELDS = ("x_m", "y_m", "z_m", "yaw_rad", "grasp", "release", "end_step")  # v0's Box


class LegacyInterface(gymnasium.Wrapper):
    """Version 0's interface over a `RopeEnv` (the ``-v0`` ids; deprecated, removed in 0.8):
    one Box action of `ACTION_FIELDS` bounded by the free arm's reach, whose first action of a
    step both grasps and reaches its waypoint; the rope's observation alone (a Box where no
    swept setting drops a node); a limit of `max_waypoints` waypoints (default 5 times the
    demonstration's). Run it under the sweep's rules (``lenient=False``), as version 0 did."""

    def __init__(self, env: RopeEnv, max_waypoints: int | None = None):
        super().__init__(env)
        self.rope_env = env
        frames = sum(step.step.frames for step in env.demo.steps)
        self.max_waypoints = 5 * frames if max_waypoints is None else max_waypoints
        if not positive_int(self.max_waypoints):
            raise ValueError(f"Expected `max_waypoints` an integer >= 1, got {max_waypoints!r}.")
        self.action_space = reach_box(env.root_poses, env.config.simulation)
        rope = env.rope_space
        # Version 0 observed the nodes as a Box where no swept setting drops one.
        drops = [getattr(model, "drop_fraction", None) for model in env.observation_models]
        self._points_only = (
            isinstance(rope, spaces.Dict)
            and set(rope.spaces) == {"points", "seen"}
            and all(drop == 0 for drop in drops)
        )
        self.observation_space = rope
        if isinstance(rope, spaces.Dict) and self._points_only:
            self.observation_space = rope["points"]
        self._waypoints = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        observation, info = self.rope_env.reset(seed=seed, options=options)
        self._waypoints = 0
        return self._rope(observation), info

    def _step(self, action):
        fields = self._checked(action)
        env = self.rope_env
        free = ArmCommand(fields[:3].copy(), float(fields[3]))
        reward = 0.0
        if not env.in_step:
            grasp = int(round(fields[4])) if fields[4] >= -0.5 else None
            begin = ArmCommand(free.position, free.yaw, grasp, bool(fields[5] >= 0.5))
            observation, reward, terminated, truncated, info = env.perform(Command(begin))
            if terminated or truncated:
                return self._rope(observation), reward, terminated, truncated, info
        self._waypoints += 1
        transition = env.perform(Command(free, end_step=bool(fields[6] >= 0.5)))
        observation, gained, terminated, truncated, info = transition
        reward += gained
        if not (terminated or truncated) and self._waypoints >= self.max_waypoints:
            observation, gained, terminated, truncated, info = env.truncate()
            reward += gained
        return self._rope(observation), reward, terminated, truncated, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self._step(action)
        if "row" in info:  # version 0's info at the end: the row's columns, unmeasured None
            info = {name: plain(value) for name, value in info["row"].items()}
        return observation, reward, terminated, truncated, info

    def _rope(self, observation: dict[str, Any]) -> Any:
        rope = observation["rope"]
        return rope["points"] if self._points_only else rope

    def _checked(self, action) -> np.ndarray:
        checked = np.asarray(action, dtype=np.float64)
        if checked.shape != self.action_space.shape or not self.action_space.contains(checked):
            raise ValueError(
                f"Expected `action` in the action space {self.action_space} (fields "
                f"{', '.join(ACTION_FIELDS)}), got {np.asarray(action).tolist()}."
            )
        return checked


def reach_box(root_poses: list[tuple[float, float, float]], config: SimConfig) -> spaces.Box:
    """Version 0's action space: every TCP position within the free arm's reach of its base,
    for each of the root poses, any yaw in [-MAX_YAW_RAD, MAX_YAW_RAD], a grasp in [-1, N],
    release and end_step in [0, 1]."""
    bases = np.array([Workspace.of(pose, config).base_xy for pose in root_poses])
    low_xy = bases.min(axis=0) - REACH_M
    high_xy = bases.max(axis=0) + REACH_M
    segments = config.rope.segments
    low = np.array([*low_xy, 0.0, -MAX_YAW_RAD, -1.0, 0.0, 0.0])
    high = np.array([*high_xy, SHOULDER_HEIGHT_M + REACH_M, MAX_YAW_RAD, segments, 1.0, 1.0])
    return spaces.Box(low, high, dtype=np.float64)


def legacy_env(
    config: BenchConfig | str | Path = "paper",
    max_waypoints: int | None = None,
    replaced_by: str = "tsmrpm/Straighten-v1",
    **kwargs: Any,
) -> LegacyInterface:
    """A ``-v0`` environment: `LegacyInterface` over a `RopeEnv` of `config` under the
    sweep's rules (`kwargs` as `RopeEnv` takes them), with a DeprecationWarning naming the
    id that replaces it."""
    warnings.warn(
        f"The -v0 environments are deprecated and version 0.8 removes them: use {replaced_by} "
        "(a Dict action per arm, the grippers and the step in the observation; docs/gym.md).",
        DeprecationWarning,
        stacklevel=3,  # gymnasium.make's caller
    )
    kwargs.setdefault("lenient", False)
    if max_waypoints is not None and positive_int(max_waypoints):
        kwargs.setdefault("max_actions", 2 * max_waypoints)  # a step's first action is two
    return LegacyInterface(RopeEnv(config, **kwargs), max_waypoints)


# -- the transfer methods as policies ----------------------------------------------------------
