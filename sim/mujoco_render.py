"""MuJoCo's offscreen renderer for the scene (`sim.mujoco_scene`): the depth camera's frames and
snapshots, headless through Mesa's EGL (``MUJOCO_GL=egl``, set where the scene is imported).

The physics model holds no arm geometry (the arms are kinematic, in models of their own), so
the renderer draws a model of its own: the scene's world, and each arm's links as bodies placed
where the arm's kinematics puts them. A frame copies the scene's positions into it, so that
rendering changes nothing in the simulation. Depth is MuJoCo's, linearised to metres along the
camera's axis between `sim.camera`'s clipping planes; the segmentation names a geom per pixel,
which says what the pixel shows and which of the rope's segments.
"""

from __future__ import annotations

import mujoco
import numpy as np
from tsmrpm_bench.sim import camera
from tsmrpm_bench.sim.camera import CameraPose, DepthImage

CAMERA = "view"


class MujocoRenderer:
    """Renders the scene's `model` (see the module's docstring) with the arms of `arms`."""

    def __init__(self, spec: mujoco.MjSpec, arms: dict, rope_segments: int, fixtures: int):
        self.arms = arms
        world = spec.worldbody
        world.add_light(
            pos=[0.0, 0.0, 3.0],
            dir=[0.0, 0.0, -1.0],
            type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
            diffuse=[0.3, 0.3, 0.3],
            specular=[0.0, 0.0, 0.0],
        )
        world.add_camera(name=CAMERA)
        self._links: list[tuple[str, int, int]] = []  # (arm, its model's body, mocap body)
        for name, arm in arms.items():
            model = arm.model
            for body in sorted(set(model.geom_bodyid)):
                link = world.add_body(name=f"{name}_link_{body}", mocap=True)
                for shape in np.flatnonzero(model.geom_bodyid == body):
                    link.add_geom(
                        type=model.geom_type[shape],
                        size=model.geom_size[shape],
                        pos=model.geom_pos[shape],
                        quat=model.geom_quat[shape],
                        rgba=model.geom_rgba[shape],
                        contype=0,
                        conaffinity=0,
                    )
                self._links.append((name, int(body), -1))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._links = [
            (name, body, int(self.model.body_mocapid[self.model.body(f"{name}_link_{body}").id]))
            for name, body, _ in self._links
        ]
        model = self.model
        # Lit about as bright as TinyRenderer draws: the colours read the same in both.
        model.vis.headlight.ambient[:] = 0.5
        model.vis.headlight.diffuse[:] = 0.4
        model.vis.headlight.specular[:] = 0.0
        model.vis.map.znear = camera.NEAR_M / model.stat.extent
        model.vis.map.zfar = camera.FAR_M / model.stat.extent
        self.camera = model.camera(CAMERA).id
        # What each geom shows, and the rope's segment of each (-1 for the rest); index -1
        # (no geom drawn) shows nothing.
        self.shows = np.full(model.ngeom + 1, camera.NOTHING)
        self.segment = np.full(model.ngeom + 1, -1)
        bodies = [int(body) for body in model.geom_bodyid]
        for geom, name in enumerate(model.body(body).name for body in bodies):
            if name.startswith("segment_"):
                self.shows[geom], self.segment[geom] = camera.ROPE, int(name.split("_")[1])
            elif "_link_" in name:
                self.shows[geom] = camera.ARM
            elif bodies[geom] == 0:
                self.shows[geom] = camera.TABLE if geom == 0 else camera.FIXTURE
        assert (self.shows == camera.ROPE).sum() == rope_segments
        assert (self.shows == camera.FIXTURE).sum() == fixtures
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def close(self) -> None:
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def image(self, qpos: np.ndarray, pose: CameraPose, labels: bool = True) -> DepthImage:
        """The frame of the scene at `qpos` seen from `pose`: its RGB, and where `labels`,
        its metric depth, what each pixel shows and the rope's segment."""
        model, data = self.model, self.data
        data.qpos[:] = qpos
        for name, body, mocap in self._links:
            arm = self.arms[name]
            data.mocap_pos[mocap] = arm.base_position + arm.base_rotation @ arm.data.xpos[body]
            rotation = arm.base_rotation @ arm.data.xmat[body].reshape(3, 3)
            mujoco.mju_mat2Quat(data.mocap_quat[mocap], rotation.reshape(9))
        mujoco.mj_kinematics(model, data)
        forward, right, up = pose.axes()
        data.cam_xpos[self.camera] = pose.eye
        # A camera looks along its -z with y up and x to the right.
        data.cam_xmat[self.camera] = np.column_stack([right, up, -forward]).reshape(9)
        model.cam_fovy[self.camera] = pose.fov_deg
        renderer = self._renderer(pose.width, pose.height)
        renderer.update_scene(data, camera=self.camera)
        rgb = renderer.render().copy()
        shape = (pose.height, pose.width)
        if not labels:
            empty = np.full(shape, -1)
            return DepthImage(pose, rgb, np.full(shape, camera.FAR_M), empty, empty)
        renderer.enable_depth_rendering()
        depth = np.minimum(renderer.render().astype(float), camera.FAR_M)
        renderer.disable_depth_rendering()
        renderer.enable_segmentation_rendering()
        segmentation = renderer.render()
        renderer.disable_segmentation_rendering()
        drawn = segmentation[:, :, 1] == mujoco.mjtObj.mjOBJ_GEOM
        geom = np.where(drawn, segmentation[:, :, 0], -1)
        return DepthImage(pose, rgb, depth, self.shows[geom], self.segment[geom])

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        if (width, height) not in self._renderers:
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
            self._renderers[width, height] = mujoco.Renderer(self.model, height, width)
        return self._renderers[width, height]
