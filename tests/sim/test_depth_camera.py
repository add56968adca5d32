"""The simulated depth camera on both engines: its depth is metric, its points lie on what it
shows, and an arm in the way hides the rope."""

import numpy as np
import pytest
from tsmrpm_bench.engines import ENGINES
from tsmrpm_bench.grid import RopeState
from tsmrpm_bench.sim import camera
from tsmrpm_bench.sim.config import SimConfig

STATE = RopeState(0.0, 0.0, 0.0, 0.2, 90.0)  # an L: 20 cm ahead, then 20 cm to the left


def _scene(engine: str):
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    return ENGINES.get(engine).scene(SimConfig(engine=engine))


ENGINE_NAMES = ["pybullet", "mujoco"]


def _view(placement, width=320, height=240, root_pose=(0.0, 0.0, 0.0)):
    position, target = camera.PLACEMENTS[placement]
    return camera.mounted(root_pose, position, target, width, height, 60.0)


def test_linear_depth_inverts_the_perspective_buffer():
    near, far = camera.NEAR_M, camera.FAR_M
    z = np.array([near, 0.3, 1.0, 2.5, far])
    buffer = (far / (far - near)) * (1.0 - near / z)  # OpenGL's [0, 1] depth of eye depth z
    np.testing.assert_allclose(camera.linear_depth(buffer), z, rtol=1e-12)


@pytest.mark.parametrize("engine", ENGINE_NAMES)
@pytest.mark.parametrize("placement", ["overhead", "oblique"])
def test_the_table_comes_back_at_the_table_s_height(engine, placement):
    # A wrong near/far mapping puts the table metres off; a wrong ray, centimetres.
    with _scene(engine) as scene:
        scene.build(STATE.nodes(), (0.0, 0.0, 0.0))
        pose = _view(placement)
        image = scene.camera_image(pose)
    rows, columns = np.nonzero(image.shows == camera.TABLE)
    points = camera.back_project(pose, image.depth_m[rows, columns], rows, columns)
    assert len(points) > 0.3 * pose.width * pose.height
    # TinyRenderer interpolates depth across the table's large triangles: a few mm at 45 deg.
    tolerance = 1e-4 if placement == "overhead" or engine == "mujoco" else 4e-3
    assert np.abs(np.median(points[:, 2])) < tolerance
    assert (image.depth_m <= camera.FAR_M * (1 + 1e-6)).all()  # FAR_M where nothing is drawn
    assert (image.segment[image.shows != camera.ROPE] == -1).all()


@pytest.mark.parametrize("engine", ENGINE_NAMES)
@pytest.mark.parametrize("placement", ["overhead", "oblique"])
def test_rope_pixels_lie_on_the_rope_and_cover_it(engine, placement):
    config_radius = 0.005
    with _scene(engine) as scene:
        scene.build(STATE.nodes(), (0.0, 0.0, 0.0))
        nodes = scene.rope.nodes()
        pose = _view(placement)
        image = scene.camera_image(pose)
    rows, columns = np.nonzero(image.shows == camera.ROPE)
    points = camera.back_project(pose, image.depth_m[rows, columns], rows, columns)
    # The segments' axes run through the nodes.
    samples = np.concatenate(
        [np.linspace(a, b, 20) for a, b in zip(nodes, nodes[1:], strict=False)]
    )
    to_axis = np.linalg.norm(points[:, None] - samples[None], axis=2).min(axis=1)
    # On the rope's surface, within its radius of its axis, give or take a pixel: a pixel on
    # the rope's edge is shown whole, its centre's ray beside the rope (4.8 mm at 1 m here).
    pixel = 2 * np.tan(np.radians(30.0)) / 240
    assert np.percentile(to_axis, 95) < config_radius + pixel
    assert np.median(to_axis) < config_radius + pixel / 2
    # Every segment shows (nothing hides this rope from these views), and a pixel's segment
    # is the one it lies on: nearest to that segment's axis.
    segment = image.segment[rows, columns]
    assert set(segment) == set(range(len(nodes) - 1))
    middles = (nodes[:-1] + nodes[1:]) / 2
    nearest = np.linalg.norm(points[:, None] - middles[None], axis=2).argmin(axis=1)
    assert np.mean(np.abs(nearest - segment) <= 1) > 0.99


@pytest.mark.parametrize("engine", ENGINE_NAMES)
def test_an_arm_between_camera_and_rope_hides_it(engine):
    # Looking at the rope's root from beyond the root arm's base, along the arm: the arm's
    # pixels cover the rope's first part, which a view from above sees.
    with _scene(engine) as scene:
        scene.build(STATE.nodes(), (0.0, 0.0, 0.0))
        base = np.array(scene.config.root_arm_base[:2])
        low = camera.mounted((0, 0, 0), (*(1.6 * base), 0.35), (0.05, 0.0, 0.0), 320, 240, 60.0)
        blocked = scene.camera_image(low)
        overhead = scene.camera_image(_view("overhead"))
    assert (blocked.shows == camera.ARM).sum() > 0
    assert (overhead.segment == 0).any()
    assert not (blocked.segment == 0).any()


def test_structured_light_noise_grows_with_the_square_of_depth():
    sigma = camera.structured_light_sigma_m(np.array([0.4, 1.0, 2.0]))
    np.testing.assert_allclose(sigma, [0.0012, 0.0012 + 0.0019 * 0.36, 0.0012 + 0.0019 * 2.56])


@pytest.mark.parametrize("engine", ENGINE_NAMES)
def test_the_mounted_camera_turns_with_the_root(engine):
    # The same rope in the root frame, the root turned by 45 degrees: the fixture, the rope
    # and the camera turn together, so the camera sees the rope the same way.
    masks = []
    for heading in (0.0, np.pi / 4):
        c, s = np.cos(heading), np.sin(heading)
        nodes = STATE.nodes() @ np.array([[c, s], [-s, c]])
        with _scene(engine) as scene:
            scene.build(nodes, (0.0, 0.0, heading))
            image = scene.camera_image(_view("overhead", root_pose=(0.0, 0.0, heading)))
            masks.append(image.shows == camera.ROPE)
    overlap = (masks[0] & masks[1]).sum() / (masks[0] | masks[1]).sum()
    assert overlap > 0.8  # rasterisation at another angle moves edge pixels only


def test_both_engines_see_the_rope_in_the_same_pixels():
    # One rope, one camera, two renderers: a rope pixel of either is within a pixel of one of
    # the other's (the rope is 1-2 pixels wide here, so rasterisation moves its edges by one).
    pytest.importorskip("mujoco")
    pixels = {}
    for engine in ENGINE_NAMES:
        with _scene(engine) as scene:
            scene.build(STATE.nodes(), (0.0, 0.0, 0.0))
            shows = scene.camera_image(_view("overhead")).shows
            pixels[engine] = np.argwhere(shows == camera.ROPE)
    apart = np.abs(pixels["pybullet"][:, None] - pixels["mujoco"][None]).max(axis=2)
    assert apart.min(axis=1).max() <= 1 and apart.min(axis=0).max() <= 1
    assert 0.8 < len(pixels["mujoco"]) / len(pixels["pybullet"]) < 1.25
