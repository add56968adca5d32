"""The transfer methods as policies: a method plans each step from the environment's
observation, as the sweep does, and sends its plan one action at a time; its episode's row is
the sweep's row of that trial and method."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from tsmrpm_bench.camera import Unobserved
from tsmrpm_bench.envs.rope_env import RopeEnv
from tsmrpm_bench.methods import Method, make_plans
from tsmrpm_bench.records import (
    Observed,
    Row,
    Status,
    error_message,
)
from tsmrpm_bench.sim.records import Step
from tsmrpm_bench.trial import (
    resolve,
)


@dataclass(frozen=True)
class PolicyEpisode:
    """A method's episode: its row (as the sweep writes it), its return, the waypoints it
    sent and its actions (the waypoints and the action beginning each step)."""

    row: Row
    reward: float
    waypoints: int
    actions: int = 0


class MethodPolicy:
    """A transfer method as a policy: at each step's start it plans the demonstration's step
    from the environment's observation, as the sweep does, and sends the plan's grasp, then
    its waypoints one per action; its episode's row is the sweep's row of that trial and
    method (timing columns apart) wherever the plan stays in the environment's workspace.

    Parameters
    ----------
    env : gymnasium.Env
        A `RopeEnv` (or one made by `gymnasium.make`).
    method : str or Method
        A method's name (with the env config's settings, as its trials have them) or object.
    """

    def __init__(self, env: gymnasium.Env, method: str | Method[Any]):
        self.env: RopeEnv = env.unwrapped  # type: ignore[assignment]
        if not isinstance(self.env, RopeEnv):
            raise TypeError(f"Expected a RopeEnv, got {type(self.env).__name__}.")
        self.chosen = method
        self.name = method if isinstance(method, str) else method.name
        self.plans: list[Step] = []
        self.registration_s = 0.0
        self._first: Observed | None = None
        self._frame = 0

    @property
    def method(self) -> Method[Any]:
        """The method with the episode's trial's settings (where it names one of the
        config's methods), else the config's."""
        if not isinstance(self.chosen, str):
            return self.chosen
        trial = getattr(self.env, "trial", None)
        if trial is not None and self.chosen in (m.name for m in trial.methods):
            return trial.method(self.chosen)
        return self.env.config.method(self.chosen)

    def reset(self) -> None:
        self.plans, self.registration_s, self._first, self._frame = [], 0.0, None, 0

    def __call__(self, observation: Any = None) -> dict[str, Any]:
        """The next action (the environment's latest observation is read from it): a new
        plan's grasp where no step has begun, else the plan's next waypoint."""
        if not self.env.in_step:
            self._plan()
        step = self.plans[-1]
        motion = step.motions[0]
        begins = not self.env.in_step
        frame = 0 if begins else self._frame
        grasp = next((g.node for g in step.grasps if g.arm == "free"), -1) if begins else -1
        action = {
            "free": {
                "position": np.array(motion.waypoints[frame], dtype=np.float64),
                "yaw": np.array([motion.yaws[frame]], dtype=np.float64),
                "grasp": np.int64(grasp),
                "release": np.int64(begins and "free" in step.releases),
            },
            "end_step": np.int64(not begins and frame == step.frames - 1),
        }
        if not self.env.action_space.contains(action):
            raise ValueError(
                f"Expected the {self.method.name} plan's waypoint {frame} in the action space "
                f"{self.env.action_space}, got {action}."
            )
        if not begins:
            self._frame += 1
        return action

    def _plan(self) -> None:
        from threadpoolctl import threadpool_limits

        env, index = self.env, len(self.plans)
        if self._first is None:
            self._first = env.observed
        once = self.method.observes_once
        observed = self._first if once else env.observed
        with threadpool_limits(1):  # as the sweep's workers plan
            planned = make_plans((self.method,), env.demo, index, observed.observation)
        outcome = planned[self.method.name]
        if outcome.error is not None:
            raise outcome.error
        assert outcome.plan is not None
        self.registration_s += outcome.registration_s
        step = resolve(outcome.plan, observed, env.trial.simulation.rope.segments)
        if step.motions[0].arm != "free" or len(step.motions) != 1:
            raise ValueError(
                f"Expected the {self.method.name} plan to move the free arm alone: the "
                "environments drive it, and the root arm as the demonstration does."
            )
        self.plans.append(step)
        self._frame = 0

    def episode(self, options: Mapping[str, Any] | None = None) -> PolicyEpisode:
        """Reset the environment (``options`` as `reset` takes them) and run the method's
        plan to the episode's end; its row, with the planning time and the episode's wall
        time in the timing columns."""
        from threadpoolctl import threadpool_limits

        started = time.perf_counter()
        try:
            self.env.reset(options=dict(options or {}))
        except Unobserved as error:  # the sweep's row: unobserved, nothing planned
            row = self.env.recorder.row(status=Status.UNOBSERVED, error=str(error))
            return PolicyEpisode(row.replace(wall_s=time.perf_counter() - started), 0.0, 0)
        self.reset()
        total, waypoints, actions, done = 0.0, 0, 0, False
        with threadpool_limits(1):  # the scores' registrations as in the sweep's workers
            while not done:
                waypoint = self.env.in_step
                try:
                    action = self()
                except Exception as error:  # noqa: BLE001 - a failed plan is a row
                    _, reward, terminated, truncated, _ = self.env.abort(error_message(error))
                else:
                    _, reward, terminated, truncated, _ = self.env.step(action)
                    waypoints, actions = waypoints + waypoint, actions + 1
                total += reward
                done = terminated or truncated
        row = self.env.row(tuple(self.plans)).replace(
            method=self.name,
            registration_s=self.registration_s,
            wall_s=time.perf_counter() - started,
        )
        return PolicyEpisode(row, total, waypoints, actions)
