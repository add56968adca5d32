"""The Gymnasium environments: the checker's contract on both versions, seeded resets, the
action's checks, the grippers and the step in the observation, the lenient rules, the limit,
random episodes, and the transfer methods as policies giving the sweep's rows."""

import math
import warnings
from pathlib import Path

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from tsmrpm_bench import configs, envs
from tsmrpm_bench.camera import MAX_CLOUD_POINTS, CameraObservation
from tsmrpm_bench.config import load_config, parse_config
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.envs import ACTION_FIELDS, MethodPolicy, RopeEnv
from tsmrpm_bench.records import TIMING_COLUMNS, NodeObservation, ObservationDefaults
from tsmrpm_bench.tasks import TASKS, columns_of
from tsmrpm_bench.trial import TrialRunner

PLUGINS = Path(__file__).parent / "plugins"
# Smoke states: TPS-RPM severs the rope in 517 and overstretches without severing in 1500.
SWEEP_STATES = (11, 517, 1500)
# SI units: the action's positions are not in [-1, 1], the observed points are unbounded (noise).
CHECKER_WARNINGS = ".*(normalized|infinity|different from the unwrapped).*"


@pytest.fixture(scope="module")
def smoke():
    env = RopeEnv("smoke")
    yield env
    env.close()


def action(x=0.0, y=0.0, z=0.005, yaw=0.0, grasp=-1, release=0, end=0):
    position = np.array([x, y, z])
    free = {"position": position, "yaw": np.array([yaw]), "grasp": grasp, "release": release}
    return {"free": free, "end_step": end}


def legacy_action(x, y, z=0.005, yaw=0.0, grasp=-1.0, release=0.0, end=0.0):
    return np.array([x, y, z, yaw, grasp, release, end])


def make_legacy(env_id, **kwargs):
    with pytest.warns(DeprecationWarning, match=envs.LEGACY_ENVIRONMENTS[env_id]):
        return gymnasium.make(env_id, **kwargs)


def checked(env):
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=CHECKER_WARNINGS)
        check_env(env)


def assert_same(got, expected):
    """Observations (nested dicts of arrays) equal to the last bit."""
    if isinstance(expected, dict):
        assert got.keys() == expected.keys()
        for key in expected:
            assert_same(got[key], expected[key])
    else:
        np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("env_id", sorted(envs.ENVIRONMENTS))
def test_environments_pass_gymnasiums_checker(env_id):
    env = gymnasium.make(env_id)
    checked(env.unwrapped)
    assert isinstance(env.action_space["free"]["grasp"], gymnasium.spaces.Discrete)
    env.close()


@pytest.mark.parametrize("env_id", sorted(envs.LEGACY_ENVIRONMENTS))
def test_the_deprecated_ids_warn_and_keep_version_0s_spaces(env_id):
    env = make_legacy(env_id)
    box = env.action_space
    assert isinstance(box, gymnasium.spaces.Box) and box.shape == (len(ACTION_FIELDS),)
    assert isinstance(env.observation_space, gymnasium.spaces.Box)
    checked(env.env)  # the checker's own wrapper aside
    env.close()


def test_the_spec_limit_is_five_times_the_demonstrations_actions(tmp_path):
    for env_id, (config, limit) in envs.ENVIRONMENTS.items():
        spec = gymnasium.spec(env_id)
        assert spec.max_episode_steps == limit and spec.kwargs == {"config": config}
        loaded = load_config(configs.resolve(config))
        demo = load_or_record(tmp_path, loaded.task_object, loaded.demo_frames, loaded.simulation)
        assert limit == envs.default_max_actions(demo)  # the environment's own, by default


def test_seeded_resets_and_steps_are_reproducible(smoke):
    other = RopeEnv("smoke", demos=None)
    try:
        runs = []
        for env in (smoke, other, smoke):
            env.action_space.seed(7)
            observation, info = env.reset(seed=3)
            transitions = [(observation, info)]
            for _ in range(4):
                step = env.step(env.action_space.sample())
                transitions.append(step)
                if step[2] or step[3]:
                    break
            runs.append(transitions)
        for run in runs[1:]:
            assert len(run) == len(runs[0])
            for got, expected in zip(run, runs[0], strict=True):
                assert_same(got[0], expected[0])
                assert got[1:] == expected[1:]
        assert runs[0][0][1]["trial_id"] in smoke.trial_ids
    finally:
        other.close()


def test_reset_places_a_named_state(smoke):
    observation, info = smoke.reset(options={"state": 517})
    state = smoke.config.trial(517).state
    np.testing.assert_array_equal(observation["rope"]["points"], state.nodes())
    assert observation["rope"]["seen"].all()
    assert (info["trial_id"], info["theta_c_deg"]) == (517, state.theta_c_deg)
    _, info = smoke.reset(options={"state": state})
    assert info["trial_id"] == 517
    with pytest.raises(ValueError, match=r"options\['state'\]"):
        smoke.reset(options={"state": 10**6})
    with pytest.raises(ValueError, match="'state' only"):
        smoke.reset(options={"trial": 1})


def test_an_action_outside_the_space_names_the_space(smoke):
    smoke.reset(options={"state": 11})
    far = action(50.0, 0.0)
    before = far["free"]["position"].copy()
    with pytest.raises(ValueError, match="action space Dict"):
        smoke.step(far)
    with pytest.raises(ValueError, match="action space Dict"):
        smoke.step(action(grasp=smoke.nodes))  # no such node
    with pytest.raises(ValueError, match="action space Dict"):
        smoke.step(np.zeros(7))
    np.testing.assert_array_equal(far["free"]["position"], before)  # the action is not changed


def test_the_observation_holds_the_grippers_and_the_step_and_an_episode_ends_in_the_row(smoke):
    observation, _ = smoke.reset(options={"state": 11})
    grippers = observation["grippers"]
    assert (grippers["root"]["held"], grippers["free"]["held"]) == (-1, -1)
    assert (observation["step"], observation["in_step"]) == (0, 0)
    free_end = observation["rope"]["points"][-1]
    observation, *_ = smoke.step(action(*free_end, yaw=0.5, grasp=20))  # the step begins
    grippers = observation["grippers"]
    assert (grippers["root"]["held"], grippers["free"]["held"]) == (0, 20)  # the clamp, ours
    assert (observation["step"], observation["in_step"]) == (0, 1)
    np.testing.assert_allclose(grippers["free"]["position"][:2], free_end, atol=0.01)
    np.testing.assert_allclose(grippers["free"]["yaw"], [0.5], atol=1e-3)
    root = smoke.config.trial(11).state.root_pose
    np.testing.assert_allclose(grippers["root"]["position"][:2], root[:2], atol=0.01)
    rewards = []
    for frame in range(3):
        point = [*(free_end + [0.0, 0.01 * (frame + 1)]), 0.01]
        step = smoke.step(action(*point, end=int(frame == 2)))
        rewards.append(step[1])
        assert smoke.observation_space.contains(step[0])
        np.testing.assert_allclose(step[0]["grippers"]["free"]["position"], point, atol=2e-3)
    observation, reward, terminated, truncated, info = step
    assert terminated and not truncated
    assert (observation["step"], observation["in_step"]) == (1, 0)
    names = [column.name for column in columns_of(TASKS.get("straighten"))]
    row = info["row"]
    assert list(row) == names and row == smoke.row()
    assert row["status"] == "ok" and row["grasp_index"] == 20 and row["method"] == "policy"
    assert info["sim_steps"] == row["sim_steps"] > 0 and row["distortion_m2"] > 0
    expected = smoke.task.reward(row)
    assert expected == pytest.approx(-1e5 * row["distortion_m2"])
    assert reward != expected  # the shaped term of the last move is added
    with pytest.raises(RuntimeError, match="reset"):
        smoke.step(action())


def test_the_spec_limit_truncates_and_scores():
    env = gymnasium.make("tsmrpm/Straighten-v1", config="smoke", max_episode_steps=3, max_actions=3)
    try:
        assert env.spec.max_episode_steps == env.unwrapped.max_actions == 3
        observation, _ = env.reset(options={"state": 11})
        free_end = observation["rope"]["points"][-1]
        for _ in range(2):
            _, _, terminated, truncated, _ = env.step(action(*free_end, grasp=20))
            assert not (terminated or truncated)
        _, _, terminated, truncated, info = env.step(action(*free_end))
        assert truncated and not terminated
        assert info["row"]["status"] == "ok" and info["row"]["distortion_m2"] is not None
    finally:
        env.close()


def test_a_clipped_waypoint_and_a_refused_grasp_are_penalised_not_fatal():
    env = RopeEnv("smoke", shaping=0.0, penalty=2.0)
    try:
        observation, _ = env.reset(options={"state": 11})
        observation, reward, terminated, *_ = env.step(action(grasp=0))  # the root arm's node
        assert (reward, terminated, observation["grippers"]["free"]["held"]) == (-2.0, False, -1)
        corner = env.action_space["free"]["position"].high  # beyond the arm's reach
        clipped = env.workspace.clip(corner)
        assert env.workspace.contains(clipped) and np.linalg.norm(clipped - corner) > 0.1
        observation, reward, terminated, *_ = env.step(action(*corner))
        assert (reward, terminated) == (-2.0, False)
        position = observation["grippers"]["free"]["position"]
        np.testing.assert_allclose(position, clipped, atol=env.trial.simulation.ik_tolerance_m)
        _, reward, terminated, *_ = env.step(action(*clipped))  # in the workspace: no penalty
        assert (reward, terminated) == (0.0, False)
    finally:
        env.close()


def test_the_sweeps_rules_end_a_grasp_of_the_held_root():
    env = RopeEnv("smoke", lenient=False)
    try:
        observation, _ = env.reset(options={"state": 11})
        root = observation["rope"]["points"][0]
        _, reward, terminated, _, info = env.step(action(*root, grasp=0))
        row = info["row"]
        assert terminated and row["status"] == "unplannable"
        assert "the root" in row["error"] and row["sim_steps"] is None
        assert reward < 0
    finally:
        env.close()


def test_a_random_policys_episodes_last_more_than_one_action(smoke):
    smoke.action_space.seed(0)
    smoke.reset(seed=0)
    lengths, actions = [], 0
    while len(lengths) < 12:
        _, _, terminated, truncated, _ = smoke.step(smoke.action_space.sample())
        actions += 1
        if terminated or truncated:
            lengths.append(actions)
            actions = 0
            smoke.reset()
    assert np.median(lengths) > 1


def test_vectors_of_environments_step():
    vector = gymnasium.make_vec(
        "tsmrpm/Straighten-v1", num_envs=2, vectorization_mode="sync", config="smoke"
    )
    try:
        observations, _ = vector.reset(seed=0)
        assert observations["rope"]["points"].shape == (2, 21, 2)
        vector.action_space.seed(0)
        for _ in range(6):  # episodes end in both, at different actions
            observations, rewards, terminated, truncated, infos = vector.step(
                vector.action_space.sample()
            )
        assert observations["grippers"]["free"]["held"].shape == (2,) and rewards.shape == (2,)
        assert infos["sim_steps"].dtype.kind == "i"
    finally:
        vector.close()


def test_the_deprecated_ids_keep_version_0s_episode():
    env = make_legacy("tsmrpm/Straighten-v0", config="smoke", max_waypoints=2)
    try:
        observation, _ = env.reset(options={"state": 11})
        np.testing.assert_array_equal(observation, env.unwrapped.config.trial(11).state.nodes())
        first = env.step(legacy_action(*observation[-1], grasp=20))  # grasps and moves
        assert not (first[2] or first[3]) and first[0].shape == observation.shape
        _, _, terminated, truncated, info = env.step(legacy_action(*observation[-1]))
        assert truncated and not terminated
        assert info["status"] == "ok" and info["distortion_m2"] is not None
        observation, _ = env.reset(options={"state": 11})
        _, _, terminated, _, info = env.step(legacy_action(*observation[0], grasp=0))
        assert terminated and info["status"] == "unplannable"  # the sweep's rules
        with pytest.raises(ValueError, match="x_m, y_m, z_m, yaw_rad, grasp, release, end_step"):
            env.reset()
            env.step(np.zeros(3))
    finally:
        env.close()


def test_the_observation_models_declare_the_rope_space():
    node = NodeObservation(drop_fraction=0.2).space(21, 2)
    assert node == NodeObservation().space(21, 2)  # drops or none: one space
    with pytest.raises(ValueError, match="one Gymnasium space"):
        envs.rope_space([NodeObservation(), CameraObservation()], 21, 2)

    class Undeclared(ObservationDefaults):
        pass

    with pytest.raises(NotImplementedError, match="Undeclared declares no Gymnasium space"):
        envs.rope_space([Undeclared()], 21, 2)


def test_dropped_nodes_are_masked_in_the_observation():
    config = parse_config({"run": {"trials": [11]}, "observation": {"drop_fraction": 0.3}})
    env = RopeEnv(config)
    try:
        observation, _ = env.reset(seed=0)
        assert env.observation_space.contains(observation)
        rope = observation["rope"]
        seen = rope["seen"].astype(bool)
        assert seen[0] and not seen.all()
        np.testing.assert_array_equal(rope["points"][seen], env.observed.observation.points)
        assert not rope["points"][~seen].any()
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
    env = gymnasium.make("tsmrpm/Straighten-v1", config=parse_config(CAMERA)).unwrapped
    try:
        observation, _ = env.reset(seed=0)
        rope = observation["rope"]
        assert set(rope) == {"cloud", "seen", "rope", "traced"}
        points = int(rope["seen"].sum())
        assert 100 < points <= MAX_CLOUD_POINTS and rope["traced"][0] == 1
        np.testing.assert_array_equal(rope["cloud"][0], env.observed.nodes[0])
        assert not rope["cloud"][points:].any()
        checked(env)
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
        assert set(env.observation_space["rope"].spaces) == {"points", "seen"}
        observation, _ = env.reset(options={"state": 11})  # the setting without drops
        assert observation["rope"]["seen"].all()
    finally:
        env.close()
