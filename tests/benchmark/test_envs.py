"""The Gymnasium environments: the checker's contract, seeded resets, the action's checks, and
the transfer methods as policies giving the sweep's rows."""

import math
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from tsmrpm_bench import envs
from tsmrpm_bench.config import parse_config
from tsmrpm_bench.envs import ACTION_FIELDS, MethodPolicy, RopeEnv
from tsmrpm_bench.records import TIMING_COLUMNS
from tsmrpm_bench.tasks import TASKS, columns_of
from tsmrpm_bench.trial import TrialRunner

PLUGINS = Path(__file__).parent / "plugins"
# Smoke states: TPS-RPM severs the rope in 517 and overstretches without severing in 1500.
SWEEP_STATES = (11, 517, 1500)


@pytest.fixture(scope="module")
def smoke():
    env = RopeEnv("smoke")
    yield env
    env.close()


def action(env, x, y, z=0.005, yaw=0.0, grasp=-1.0, release=0.0, end=0.0):
    return np.array([x, y, z, yaw, grasp, release, end])


@pytest.mark.parametrize("env_id", sorted(envs.ENVIRONMENTS))
def test_environments_pass_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id)
    with warnings.catch_warnings():
        # SI units: the action Box is not [-1, 1], the observed points are unbounded (noise).
        warnings.filterwarnings("ignore", message=".*(normalized|infinity).*")
        check_env(env.unwrapped)
    env.close()


def test_seeded_resets_and_steps_are_reproducible(smoke):
    other = RopeEnv("smoke", demos=None)
    try:
        runs = []
        for env in (smoke, other, smoke):
            env.action_space.seed(7)
            observation, info = env.reset(seed=3)
            transitions = [(observation, info)]
            for _ in range(3):
                step = env.step(env.action_space.sample())
                transitions.append(step)
                if step[2] or step[3]:
                    break
            runs.append(transitions)
        for run in runs[1:]:
            assert len(run) == len(runs[0])
            for got, expected in zip(run, runs[0], strict=True):
                np.testing.assert_array_equal(got[0], expected[0])
                assert got[1:] == expected[1:]
        assert runs[0][0][1]["trial_id"] in smoke.trial_ids
    finally:
        other.close()


def test_reset_places_a_named_state(smoke):
    observation, info = smoke.reset(options={"state": 517})
    state = smoke.config.trial(517).state
    np.testing.assert_array_equal(observation, state.nodes())
    assert (info["trial_id"], info["theta_c_deg"]) == (517, state.theta_c_deg)
    _, info = smoke.reset(options={"state": state})
    assert info["trial_id"] == 517
    with pytest.raises(ValueError, match=r"options\['state'\]"):
        smoke.reset(options={"state": 10**6})
    with pytest.raises(ValueError, match="'state' only"):
        smoke.reset(options={"trial": 1})


def test_an_action_outside_the_space_names_the_space(smoke):
    smoke.reset(options={"state": 11})
    far = action(smoke, 50.0, 0.0)
    before = far.copy()
    with pytest.raises(ValueError, match="action space Box"):
        smoke.step(far)
    with pytest.raises(ValueError, match="x_m, y_m, z_m, yaw_rad, grasp, release, end_step"):
        smoke.step(np.zeros(3))
    np.testing.assert_array_equal(far, before)  # the action is not changed
    assert len(ACTION_FIELDS) == smoke.action_space.shape[0]


def test_an_episode_ends_in_the_tasks_row(smoke):
    observation, _ = smoke.reset(options={"state": 11})
    free_end = observation[-1]
    rewards = []
    for frame in range(3):
        point = free_end + [0.0, 0.01 * (frame + 1)]
        grasp = 20 if frame == 0 else -1
        step = smoke.step(action(smoke, *point, grasp=grasp, end=float(frame == 2)))
        rewards.append(step[1])
        assert smoke.observation_space.contains(step[0])
    _, reward, terminated, truncated, info = step
    assert terminated and not truncated
    names = [column.name for column in columns_of(TASKS.get("straighten"))]
    assert list(info) == names
    assert info["status"] == "ok" and info["grasp_index"] == 20 and info["method"] == "policy"
    assert info["sim_steps"] > 0 and info["distortion_m2"] > 0
    row = smoke.row()
    expected = smoke.task.reward(row)
    assert expected == pytest.approx(-1e5 * row["distortion_m2"])
    assert reward != expected  # the shaped term of the last move is added
    with pytest.raises(RuntimeError, match="reset"):
        smoke.step(action(smoke, 0.0, 0.0))


def test_the_waypoint_limit_truncates_and_scores():
    env = RopeEnv("smoke", max_waypoints=2)
    try:
        observation, _ = env.reset(options={"state": 11})
        first = env.step(action(env, *observation[-1], grasp=20))
        assert not (first[2] or first[3])
        _, _, terminated, truncated, info = env.step(action(env, *observation[-1]))
        assert truncated and not terminated
        assert info["status"] == "ok" and info["distortion_m2"] is not None
    finally:
        env.close()


def test_grasping_the_held_root_is_unplannable(smoke):
    observation, _ = smoke.reset(options={"state": 11})
    _, reward, terminated, _, info = smoke.step(action(smoke, *observation[0], grasp=0))
    assert terminated and info["status"] == "unplannable"
    assert "the root" in info["error"] and info["sim_steps"] is None
    assert reward < 0


def test_dropped_nodes_make_a_dict_observation():
    config = parse_config({"run": {"trials": [11]}, "observation": {"drop_fraction": 0.3}})
    env = RopeEnv(config)
    try:
        observation, _ = env.reset(seed=0)
        assert isinstance(env.observation_space, gymnasium.spaces.Dict)
        assert env.observation_space.contains(observation)
        seen = observation["seen"].astype(bool)
        assert seen[0] and not seen.all()
        np.testing.assert_array_equal(observation["points"][seen], env.observed.observation.points)
    finally:
        env.close()


def _same_row(got, expected):
    for column in expected:
        if column in TIMING_COLUMNS:
            continue
        a, b = got[column], expected[column]
        if isinstance(b, float) and math.isnan(b):
            assert isinstance(a, float) and math.isnan(a), column
        else:
            assert a == b, (column, a, b)


@pytest.mark.parametrize("trial_id", SWEEP_STATES)
def test_a_method_as_policy_gives_the_sweeps_row(smoke, trial_id):
    rows = TrialRunner(smoke.config, smoke.demo)(trial_id)
    assert any(row["severed"] for row in rows) == (trial_id == 517)
    for expected in rows:
        episode = MethodPolicy(smoke, expected["method"]).episode({"state": trial_id})
        _same_row(episode.row, expected)
        assert episode.row["registration_s"] > 0 and episode.row["wall_s"] > 0
        assert episode.waypoints <= smoke.config.demo_frames


def test_a_method_as_policy_gives_the_sweeps_row_over_two_steps():
    config = parse_config(
        {"run": {"task": "pull-middle", "plugins": ["two_step_task.py"], "methods": ["tsm-rpm"]}},
        base=PLUGINS,
    )
    env = RopeEnv(config)
    try:
        (expected,) = TrialRunner(config, env.demo)(1)
        episode = MethodPolicy(env, "tsm-rpm").episode({"state": 1})
        assert expected["steps_done"] == 2
        _same_row(episode.row, expected)
    finally:
        env.close()


CAMERA = {
    "run": {"task": "straighten", "methods": ["tps-rpm", "tsm-rpm"], "trials": [517]},
    "observation": {"model": "camera", "depth_noise": True, "camera": {"placement": "overhead"}},
}


def test_a_camera_environment_observes_the_cloud_and_passes_the_checker():
    env = gymnasium.make("tsmrpm/Straighten-v0", config=parse_config(CAMERA)).unwrapped
    try:
        observation, _ = env.reset(seed=0)
        assert set(observation) == {"cloud", "seen", "rope", "traced"}
        points = int(observation["seen"].sum())
        assert 100 < points <= envs.MAX_CLOUD_POINTS and observation["traced"][0] == 1
        np.testing.assert_array_equal(observation["cloud"][0], env.observed.nodes[0])
        assert not observation["cloud"][points:].any()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*(normalized|infinity).*")
            check_env(env)
    finally:
        env.close()


def test_a_method_as_policy_gives_the_sweeps_row_through_the_camera():
    config = parse_config(CAMERA)
    env = RopeEnv(config)
    try:
        rows = TrialRunner(config, env.demo)(517)
        assert {row["camera"] for row in rows} == {"overhead"}
        for expected in rows:
            episode = MethodPolicy(env, expected["method"]).episode({"state": 517})
            _same_row(episode.row, expected)
    finally:
        env.close()


def test_a_swept_drop_fraction_gives_the_masked_space_to_every_setting():
    config = parse_config({"run": {"trials": [11]}, "observation": {"drop_fraction": [0.0, 0.2]}})
    env = RopeEnv(config)
    try:
        assert set(env.observation_space.spaces) == {"points", "seen"}
        observation, _ = env.reset(options={"state": 11})  # the setting without drops
        assert observation["seen"].all()
    finally:
        env.close()
