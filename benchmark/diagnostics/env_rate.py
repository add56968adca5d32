"""Steps per second of the Gymnasium environments under a random policy: one environment, and
vectors of `envs` environments (`gymnasium.vector.SyncVectorEnv`, `AsyncVectorEnv`).

Actions are drawn from the action space, seeded; resets, the settling, the tracking and the
end-of-episode scores are included (a vector's autoresets too), the demonstration's recording
and the first reset are not. A vector's rate is its environments' actions per second (the
step that autoresets an ended environment counts no action of it, its reset's time does).
Medians of `rounds`, and the median length of the single environment's episodes (actions).

    python -m tsmrpm_bench.diagnostics.env_rate [--env tsmrpm/Straighten-v1] [--rounds 3]
        [--config paper-mujoco]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import gymnasium
import numpy as np
import tsmrpm_bench.envs  # noqa: F401 - registers the environments


def single_rate(
    env_id: str, actions: int, seed: int, config: str | None = None
) -> tuple[float, list[int]]:
    """Actions per second of one environment (of `config`, a shipped config's name or a path,
    where given), and its episodes' lengths."""
    env = gymnasium.make(env_id, **_config(config))
    env.action_space.seed(seed)
    env.reset(seed=seed)
    lengths, length = [], 0
    started = time.perf_counter()
    for _ in range(actions):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        length += 1
        if terminated or truncated:
            lengths.append(length)
            length = 0
            env.reset()
    seconds = time.perf_counter() - started
    env.close()
    return actions / seconds, lengths


def vector_rate(
    env_id: str, mode: str, envs: int, steps: int, seed: int, config: str | None = None
) -> float:
    """Actions per second of the environments of a vector of `envs` (`mode` "sync" or
    "async")."""
    vector = gymnasium.make_vec(env_id, num_envs=envs, vectorization_mode=mode, **_config(config))
    vector.action_space.seed(seed)
    vector.reset(seed=seed)
    actions, resetting = 0, np.zeros(envs, dtype=bool)
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = vector.step(vector.action_space.sample())
        actions += int((~resetting).sum())  # an ended environment's next step resets it
        resetting = terminated | truncated
    seconds = time.perf_counter() - started
    vector.close()
    return actions / seconds


def _config(config: str | None) -> dict:
    return {} if config is None else {"config": config}


def measure(
    env_id: str, rounds: int, actions: int, envs: int, config: str | None = None
) -> dict[str, float]:
    """The medians over `rounds` (each with its own seed) of the rates, and of the lengths."""
    singles, lengths, syncs, asyncs = [], [], [], []
    for seed in range(rounds):
        rate, episodes = single_rate(env_id, actions, seed, config)
        singles.append(rate)
        lengths.extend(episodes)
        if envs:
            syncs.append(vector_rate(env_id, "sync", envs, actions // envs, seed, config))
            asyncs.append(vector_rate(env_id, "async", envs, actions // envs, seed, config))
    return {
        "single_steps_per_s": statistics.median(singles),
        "sync_steps_per_s": statistics.median(syncs) if envs else float("nan"),
        "async_steps_per_s": statistics.median(asyncs) if envs else float("nan"),
        "episode_actions_median": float(np.median(lengths)),
        "episodes": float(len(lengths)),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="tsmrpm/Straighten-v1")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--actions", type=int, default=200, help="per round and environment kind")
    parser.add_argument("--envs", type=int, default=2, help="environments of a vector (0: none)")
    parser.add_argument("--config", help="a shipped config's name or a path (default: the id's)")
    args = parser.parse_args(argv)
    figures = measure(args.env, args.rounds, args.actions, args.envs, args.config)
    on = f" on {args.config}" if args.config else ""
    print(
        f"{args.env}{on}, medians of {args.rounds} rounds of {args.actions} random actions: "
        f"{figures['single_steps_per_s']:.1f} steps/s alone, "
        f"{figures['sync_steps_per_s']:.1f} in a SyncVectorEnv of {args.envs}, "
        f"{figures['async_steps_per_s']:.1f} in an AsyncVectorEnv of {args.envs}; "
        f"episodes of {figures['episode_actions_median']:g} actions in the median "
        f"({figures['episodes']:.0f} episodes)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
