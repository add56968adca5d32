"""Gymnasium environments of the rope tasks: the benchmark's scene, observation and scores, the
free gripper driven one grasp or waypoint per action.

Importing this module registers ``tsmrpm/Straighten-v1`` (the paper config's task and states),
``tsmrpm/Wind-v1`` (the wind config's) and ``tsmrpm/Loop-v1`` (the loop config's, observed in
3D), each with its ``max_episode_steps``; ``gymnasium.make(id, config=...)`` takes any other
config (a shipped config's name, a path, or a `config.BenchConfig`). The ``-v0`` ids, with
version 0's Box action and observation and the sweep's rules, still work through
`LegacyInterface` and warn (DeprecationWarning); version 0.8 removes them.

An episode is one trial of the config, run through the sweep's own code paths: the trial
record and its observation (`trial.observe`), the IK tracking of `sim.execute.Run` one waypoint
at a time, and the task's scores (`trial.TrialRecorder`), so that its row is the sweep's row of
the same plan (`MethodPolicy` shows it for the transfer methods).

A *step* is a step of the task's demonstration, taken as `Run` takes it: the step's first
action begins it (`Run.begin_step`: the free arm's release and grasp, the root arm's as the
demonstration's, the rope settles), every later action is one waypoint (`Run.reach`), and the
waypoint whose action sets ``end_step`` ends it (`Run.end_step`: the rope settles and is
observed as the sweep observes it before the next step). Where a waypoint lies beyond the free
arm's workspace it is clipped into it, and a grasp of a node the other arm holds (or out of
reach) is refused, each with a penalty (``lenient``, the default; the sweep's rules end the
trial instead). docs/gym.md gives the spaces, the rules and the reward.
"""

from __future__ import annotations

import gymnasium
from tsmrpm_bench.configs import ENVIRONMENTS, LEGACY_ENVIRONMENTS
from tsmrpm_bench.envs.legacy import ACTION_FIELDS, LegacyInterface, legacy_env, reach_box
from tsmrpm_bench.envs.policy import MethodPolicy, PolicyEpisode
from tsmrpm_bench.envs.rope_env import POLICY, ArmCommand, Command, RopeEnv, default_max_actions
from tsmrpm_bench.envs.spaces import (
    Workspace,
    action_space,
    gripper_space,
    observation_space,
    position_space,
    rope_space,
)

__all__ = [
    "ACTION_FIELDS",
    "ENVIRONMENTS",
    "LEGACY_ENVIRONMENTS",
    "POLICY",
    "ArmCommand",
    "Command",
    "LegacyInterface",
    "MethodPolicy",
    "PolicyEpisode",
    "RopeEnv",
    "Workspace",
    "action_space",
    "default_max_actions",
    "gripper_space",
    "legacy_env",
    "observation_space",
    "position_space",
    "reach_box",
    "register",
    "rope_space",
]


def register() -> None:
    """Register the environments' ids with Gymnasium (importing this module does)."""
    for env_id, (config, max_episode_steps) in ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                "tsmrpm_bench.envs:RopeEnv",
                kwargs={"config": config},
                max_episode_steps=max_episode_steps,
            )
    for env_id, replaced_by in LEGACY_ENVIRONMENTS.items():
        if env_id not in gymnasium.registry:
            config = ENVIRONMENTS[replaced_by][0]
            kwargs = {"config": config, "replaced_by": replaced_by}
            gymnasium.register(env_id, "tsmrpm_bench.envs:legacy_env", kwargs=kwargs)


register()
