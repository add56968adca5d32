import matplotlib.image
import numpy as np
import pytest
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim.records import Cylinder
from tsmrpm_bench.sim.render import save_snapshot, snapshot
from tsmrpm_bench.sim.scene import Scene


@pytest.mark.parametrize("view", ["top", "perspective"])
def test_snapshots_show_the_red_rope_and_save_as_png(view, tmp_path):
    state = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)
    with Scene() as scene:
        scene.build(state.nodes(), (0.0, 0.0, 0.0), fixtures=(Cylinder(0.3, 0.2, 0.02, 0.10),))
        image = snapshot(scene.client, (0.1, 0.1, 0.0), view, width=160, height=120)

    assert image.shape == (120, 160, 3) and image.dtype == np.uint8
    red = (image[:, :, 0] > 150) & (image[:, :, 1] < 60) & (image[:, :, 2] < 60)
    assert red.sum() > 10  # the rope is in view
    path = save_snapshot(tmp_path / f"{view}.png", image)
    assert matplotlib.image.imread(path).shape[:2] == (120, 160)


def test_unknown_view_is_refused():
    with Scene() as scene, pytest.raises(ValueError, match="`view`"):
        snapshot(scene.client, (0, 0, 0), "side")
