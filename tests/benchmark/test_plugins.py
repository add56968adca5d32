"""Methods and tasks as plug-ins: every built-in together, one from a module outside the
package through the sweep and the report, a task of the same kind, any executor."""

import shutil
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from tsmrpm_bench.cli import main
from tsmrpm_bench.config import ConfigError, load_config, parse_config
from tsmrpm_bench.demonstration import load_or_record
from tsmrpm_bench.methods import METHODS
from tsmrpm_bench.plugins import PluginError, Registry, hook
from tsmrpm_bench.sim.scene import Scene
from tsmrpm_bench.sweep import run_sweep
from tsmrpm_bench.tasks import TASKS
from tsmrpm_bench.trial import run_trial

from tests.benchmark.runs import SMOKE
from tests.benchmark.test_sweep import by_key, key, read_csv

PLUGINS = Path(__file__).parent / "plugins"
BUILT_IN = ["tps-rpm", "tsm-rpm", "tps-rpm-anchored", "tsm-rpm-anchored", "tsm-rpm-tangent"]


def _run_folder(smoke_run, tmp_path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(smoke_run[0] / "demos", out / "demos")  # the same demonstration settings
    return out


def test_every_built_in_method_in_one_config_gives_ok_rows(smoke_run, tmp_path):
    config = tmp_path / "all.toml"
    config.write_text(f"[run]\ntrials = [11, 2121, 5555]\nmethods = {BUILT_IN}\n".replace("'", '"'))
    out = _run_folder(smoke_run, tmp_path)

    code = main(["run", "--config", str(config), "--out", str(out), "--workers", "2"])

    assert code == 0
    rows = read_csv(out / "trials.csv")[1]
    assert sorted({row["method"] for row in rows}) == sorted(BUILT_IN)
    assert [(row["method"], row["status"]) for row in rows if row["status"] != "ok"] == []
    assert len(rows) == 3 * len(BUILT_IN)


def test_methods_share_a_registration_only_when_they_declare_the_same_one():
    requests = {name: METHODS.get(name).registration() for name in BUILT_IN}

    assert requests["tps-rpm"] == requests["tsm-rpm"]
    assert requests["tps-rpm-anchored"] == requests["tsm-rpm-anchored"]
    assert requests["tps-rpm"] != requests["tps-rpm-anchored"]
    assert requests["tsm-rpm-tangent"] is None  # it registers the tangent graphs itself


def test_a_method_from_a_plugin_file_runs_through_the_sweep_and_the_report(smoke_run, tmp_path):
    config = tmp_path / "plugin.toml"
    plugin = PLUGINS / "clamped_tps.py"
    config.write_text(
        f'[run]\ntrials = [11, 2121]\nmethods = ["tps-rpm", "tps-rpm-clamped"]\n'
        f'plugins = ["{plugin}"]\n'
    )
    out = _run_folder(smoke_run, tmp_path)

    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "2"]) == 0
    assert main(["report", str(out)]) == 0

    rows = read_csv(out / "trials.csv")[1]
    clamped = [row for row in rows if row["method"] == "tps-rpm-clamped"]
    assert [row["status"] for row in clamped] == ["ok", "ok"]
    # The clamp keeps the waypoints within 99% of the rope's length of the root.
    assert all(float(row["max_gripper_distance_m"]) <= 0.99 * 0.40 + 1e-9 for row in clamped)
    smoke = by_key(read_csv(smoke_run[0] / "trials.csv")[1])
    for row in rows:
        if row["method"] == "tps-rpm":  # unchanged beside the plug-in (in another config)
            ours, theirs = by_key([row])[key(row)], dict(smoke[key(row)])
            assert ours.pop("config_id") != theirs.pop("config_id")
            assert ours == theirs
    table = (out / "table1.md").read_text()
    # The table names a method by its label: the plug-in's own, not the TPS-RPM it extends.
    assert "| TPS-RPM (clamped) | this run" in table
    assert (out / "figures" / "final_shapes.png").exists()  # a panel per method, the plug-in too


def test_a_plugin_module_by_name_and_an_unknown_one(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))
    config = parse_config({"run": {"plugins": ["clamped_tps"], "methods": ["tps-rpm-clamped"]}})
    assert config.methods == ("tps-rpm-clamped",)

    with pytest.raises(ConfigError, match="run.plugins: Plug-in 'no_such_module' failed"):
        parse_config({"run": {"plugins": ["no_such_module"]}})
    with pytest.raises(ConfigError, match="run.methods must be one of .*got 'icp'"):
        parse_config({"run": {"methods": ["icp"]}})


def test_an_entry_point_registers_a_plugin(tmp_path, monkeypatch):
    # A distribution's metadata as pip installs it, naming the plug-in's method object.
    info = tmp_path / "lab_methods-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lab-methods\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(
        "[tsmrpm_bench.methods]\nclamped = clamped_tps:CLAMPED\n"
    )
    monkeypatch.syspath_prepend(str(PLUGINS))
    monkeypatch.syspath_prepend(str(tmp_path))
    registry = Registry("method")

    assert registry.names() == ["tps-rpm-clamped"]
    assert registry.get("tps-rpm-clamped").reach == 0.99
    with pytest.raises(PluginError, match="Unknown method 'cpd'; known: tps-rpm-clamped"):
        registry.get("cpd")


def test_a_task_from_a_plugin_runs_one_trial(tmp_path):
    plugin = PLUGINS / "post_task.py"
    config = tmp_path / "post.toml"
    config.write_text(
        f'[run]\ntask = "straighten-beside-post"\nmethods = ["tsm-rpm"]\nplugins = ["{plugin}"]\n'
    )
    bench = load_config(config)
    task = TASKS.get("straighten-beside-post")
    demo = load_or_record(tmp_path / "demos", bench.task, bench.demo_frames, bench.simulation)

    with Scene(bench.simulation) as scene:
        outcome = run_trial(bench.trial(2121), demo, scene)[0]
        assert len(scene.fixtures) == 1  # the post stood in the trial's scene

    assert outcome.row.task == "straighten-beside-post" and outcome.row.status == "ok"
    final = outcome.execution.final_nodes
    assert 0 <= outcome.row.distortion_m2 < 0.40
    assert task.fixtures(demo.nodes[0, :, :2], bench.simulation)[0].radius_m == 0.015
    assert final.shape == (21, 3)


def test_the_sweep_runs_on_a_thread_pool_with_the_same_rows(smoke_run, tmp_path):
    config = load_config(SMOKE)
    out = _run_folder(smoke_run, tmp_path)
    ids = [11, 4001]

    run_sweep(config, out, ids, workers=2, executor_factory=ThreadPoolExecutor)

    smoke = by_key(read_csv(smoke_run[0] / "trials.csv")[1])
    rows = by_key(read_csv(out / "trials.csv")[1])
    assert rows == {k: v for k, v in smoke.items() if k[0] in ids}
    assert "pybullet" in sys.modules


def test_a_method_of_version_0_2_s_protocol_is_refused_pointing_to_its_migration():
    from dataclasses import dataclass

    from tsmrpm_bench.methods import register_method

    @dataclass(frozen=True)
    class OldMethod:  # as docs/extending.md showed it in version 0.2
        name: str = "old-method"

        def registration(self, config):
            return None

        def plan(self, demonstration, observation, registration, config):
            raise AssertionError("never planned")

    with pytest.raises(TypeError, match=r"version 0.2's .*CHANGELOG.md's 0.3.0 Migration"):
        register_method(OldMethod())
    assert "old-method" not in METHODS.names()


def test_a_plug_in_of_version_0_5_is_refused_naming_the_hooks_it_lacks():
    # A method and a task as version 0.5's docs wrote them: no `observes_once`, no
    # `simulation` or `reward`. Version 0.6 ran them on defaults with a warning; 0.7 requires
    # the hooks, and the refusal says which and what to subclass.
    from dataclasses import dataclass

    from tsmrpm_bench.methods import TpsRpm, register_method
    from tsmrpm_bench.paper import Straighten
    from tsmrpm_bench.tasks import register_task

    @dataclass(frozen=True)
    class OldTpsRpm:
        name: str = "tps-rpm-0-5"
        label: str = "TPS-RPM (0.5)"

        def registration(self):
            return TpsRpm().registration()

        def plan(self, demonstration, step, observation, registration):
            return TpsRpm().plan(demonstration, step, observation, registration)

    class OldStraighten:  # every hook of 0.5's protocol, none of 0.6's
        name = "straighten-0-5"
        training_state = Straighten().training_state
        observation_model = Straighten().observation_model
        state_columns = Straighten().state_columns
        scores = Straighten().scores
        states = Straighten().states
        fixtures = Straighten().fixtures
        teacher = Straighten().teacher
        score = Straighten().score

    with pytest.raises(TypeError, match=r"MethodDefaults.*lacks `observes_once`"):
        register_method(OldTpsRpm())
    with pytest.raises(TypeError, match=r"RopeTask.*lacks `simulation`, `reward`"):
        register_task(OldStraighten())
    assert "tps-rpm-0-5" not in METHODS.names() and "straighten-0-5" not in TASKS.names()


def test_a_plug_in_of_version_0_6_without_the_hooks_of_0_7_runs_with_a_warning():
    # A method and a task as version 0.6 wrote them, without the hooks 0.7 declares
    # (`registration_for`, ...; `settings_of`, `reference`, `report_figures`, ...): they run
    # on their kinds' defaults and say so once.
    from dataclasses import dataclass

    from tsmrpm_bench.methods import MethodDefaults, TpsRpm, register_method
    from tsmrpm_bench.paper import Straighten
    from tsmrpm_bench.records import Observation
    from tsmrpm_bench.tasks import RopeTask, register_task

    @dataclass(frozen=True)
    class TpsRpm06:
        name: str = "tps-rpm-0-6"
        label: str = "TPS-RPM (0.6)"
        observes_once: bool = False

        def registration(self):
            return TpsRpm().registration()

        def plan(self, demonstration, step, observation, registration):
            return TpsRpm().plan(demonstration, step, observation, registration)

    class Straighten06:
        name = "straighten-0-6"
        training_state = Straighten().training_state
        observation_model = Straighten().observation_model
        state_columns = Straighten().state_columns
        scores = Straighten().scores
        states = Straighten().states
        fixtures = Straighten().fixtures
        teacher = Straighten().teacher
        score = Straighten().score
        simulation = Straighten().simulation
        reward = Straighten().reward

    with pytest.warns(DeprecationWarning) as warned:
        method = register_method(TpsRpm06())
        task = register_task(Straighten06())
    said = [str(warning.message) for warning in warned]
    assert any("lacks the hook `registration_for`" in text and "MethodDefaults" in text
               for text in said)  # fmt: skip
    assert any("lacks the hook `reference`" in text and "RopeTask" in text for text in said)
    observation = Observation(np.zeros((3, 2)), 0.4)
    assert hook(method, "registration_for", MethodDefaults)(observation) == TpsRpm().registration()
    assert hook(task, "reference", RopeTask) is None
    assert METHODS.get("tps-rpm-0-6") is method and TASKS.get("straighten-0-6") is task


def test_the_paper_s_names_of_0_6_in_tasks_still_import_with_a_warning():
    import tsmrpm_bench.tasks as tasks
    from tsmrpm_bench.paper import Straighten

    with pytest.warns(DeprecationWarning, match="moved to tsmrpm_bench.paper.tasks"):
        assert tasks.Straighten is Straighten
    with pytest.raises(AttributeError):
        tasks.NotAName  # noqa: B018


def test_an_observation_model_from_a_plugin_is_configured_swept_and_reported(tmp_path):
    plugin = PLUGINS / "biased_nodes.py"
    config = tmp_path / "biased.toml"
    config.write_text(
        f'[run]\nmethods = ["tsm-rpm"]\ntrials = [2121]\nplugins = ["{plugin}"]\n'
        '[observation]\nmodel = "biased-nodes"\nbias_m = [0.0, 0.01]\n'
    )
    bench = load_config(config)
    assert bench.sweep == (("observation.bias_m", (0.0, 0.01)),)
    out = tmp_path / "out"
    assert main(["run", "--config", str(config), "--out", str(out), "--workers", "1"]) == 0
    _, rows = read_csv(out / "trials.csv")
    assert [row["bias_m"] for row in rows] == ["0.0", "0.01"]
    assert [float(row["bias_seen_m"]) for row in rows] == pytest.approx([0.0, 0.01])
    assert all(row["status"] == "ok" for row in rows)
    assert main(["report", str(out)]) == 0
    table = (out / "table1.md").read_text()
    assert "bias_seen_m" in table  # the model's measure, summarised from its declaration
    with pytest.raises(ConfigError, match=r"\[observation\]: Expected `bias_m` in \[0, 0.05\]"):
        parse_config({"observation": {"model": "biased-nodes", "bias_m": 0.2}})
    with pytest.raises(ConfigError, match="noise_std_m is not a setting of the biased-nodes"):
        parse_config({"observation": {"model": "biased-nodes", "noise_std_m": 0.001}})


def test_a_trial_runs_in_the_scene_of_the_config_s_engine(tmp_path):
    plugin = PLUGINS / "counted_engine.py"
    counted = tmp_path / "counted.toml"
    counted.write_text(
        f'[run]\nmethods = ["tsm-rpm"]\ntrials = [2121]\nplugins = ["{plugin}"]\n'
        '[simulation]\nengine = "counted-pybullet"\n'
    )
    plain = tmp_path / "plain.toml"
    plain.write_text('[run]\nmethods = ["tsm-rpm"]\ntrials = [2121]\n')
    load_config(counted)  # imports the plug-in here, as `run` does before its demonstration
    engine = next(m for n, m in sys.modules.items() if n.startswith("tsmrpm_bench_plugin_counted"))
    engine.OPENED.clear()
    rows = {}
    for name in ("counted", "plain"):
        out = tmp_path / name
        config = tmp_path / f"{name}.toml"
        assert main(["run", "--config", str(config), "--out", str(out), "--workers", "1"]) == 0
        rows[name] = read_csv(out / "trials.csv")[1][0]
    assert engine.OPENED == ["counted-pybullet"]  # the demonstration's scene, in this process
    assert rows["counted"]["config_id"] != rows["plain"]["config_id"]
    assert rows["counted"]["engine"] == "counted-pybullet" and rows["plain"]["engine"] == "pybullet"
    named = {"config_id", "engine", "registration_s", "wall_s"}
    assert {k: v for k, v in rows["counted"].items() if k not in named} == {
        k: v for k, v in rows["plain"].items() if k not in named
    }  # the same physics under another name: the same row


# The generic parts of the harness: they iterate over the plug-ins and name none.
GENERIC = ["config.py", "sweep.py", "trial.py", "run_folder.py", "compare.py",
           "envs/__init__.py", "envs/spaces.py", "envs/rope_env.py", "envs/policy.py",
           "envs/legacy.py",
           "cli.py", "show.py", "workers.py", "cluster.py", "demonstration.py",
           "report/__init__.py", "report/tables.py", "report/conditions.py",
           "report/plots.py", "report/figures.py", "report/replays.py"]  # fmt: skip
# What a generic module may name: the extras' dependencies, in the install hint.
ALLOWED = {"cli.py": {"pybullet", "mujoco"}}


@pytest.mark.parametrize("module", GENERIC)
def test_no_generic_module_names_a_plug_in(module):
    import ast

    import tsmrpm_bench
    from tsmrpm_bench import paper  # noqa: F401 - every built-in registered
    from tsmrpm_bench.engines import ENGINES
    from tsmrpm_bench.records import OBSERVATIONS

    registries = (METHODS, TASKS, OBSERVATIONS, ENGINES)
    names = {name for registry in registries for name in registry.names()}
    classes = {type(item).__name__ for item in (*map(METHODS.get, METHODS.names()),
                                                *map(TASKS.get, TASKS.names()),
                                                *map(ENGINES.get, ENGINES.names()))}  # fmt: skip
    classes |= {model.__name__ for model in map(OBSERVATIONS.get, OBSERVATIONS.names())}
    source = (Path(tsmrpm_bench.__file__).parent / module).read_text()
    tree = ast.parse(source)
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
                  and node.body and isinstance(node.body[0], ast.Expr)}  # fmt: skip
    named = sorted(
        {node.value for node in ast.walk(tree) if isinstance(node, ast.Constant)
         and node.value in names and id(node) not in docstrings}
        | {node.id for node in ast.walk(tree) if isinstance(node, ast.Name) and node.id in classes}
        | {node.attr for node in ast.walk(tree)
           if isinstance(node, ast.Attribute) and node.attr in classes}
    )  # fmt: skip
    named = [name for name in named if name not in ALLOWED.get(module, ())]
    assert not named, f"{module} names the plug-ins {named}"


def test_the_command_line_offers_the_registration_variants_the_diagnostic_has():
    from tsmrpm_bench.diagnostics import QUALITY_VARIANTS
    from tsmrpm_bench.diagnostics.registration_quality import VARIANTS

    assert tuple(VARIANTS) == QUALITY_VARIANTS
