import numpy as np
import pytest
from tsmrpm_bench.engines import ENGINES
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim.config import SimConfig
from tsmrpm_bench.sim.records import Cylinder


def _scene(engine: str):
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    return ENGINES.get(engine).scene(SimConfig(engine=engine))


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
@pytest.mark.parametrize("view", ["top", "perspective"])
def test_snapshots_show_the_red_rope_and_the_blue_post(engine, view):
    state = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)
    with _scene(engine) as scene:
        scene.build(state.nodes(), (0.0, 0.0, 0.0), fixtures=(Cylinder(0.3, 0.2, 0.02, 0.10),))
        image = scene.snapshot((0.1, 0.1, 0.0), view, width=160, height=120)

    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    red = (image[:, :, 0] > 150) & (image[:, :, 1] < 60) & (image[:, :, 2] < 60)
    blue = (image[:, :, 2] > 150) & (image[:, :, 0] < 60)
    assert red.sum() > 10 and blue.sum() > 10  # the rope and the post are in view


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_unknown_view_is_refused(engine):
    with _scene(engine) as scene, pytest.raises(ValueError, match="`view`"):
        scene.build(RopeState(0.0, 0.0, 0.0, 0.2, 90.0).nodes(), (0.0, 0.0, 0.0))
        scene.snapshot((0, 0, 0), "side")
