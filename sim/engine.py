"""What a trial needs of a physics engine's scene, whichever engine builds it
(`tsmrpm_bench.engines`): the protocol `sim.execute.Run` drives. PyBullet's scene
(`sim.scene.Scene`) implements it."""

from __future__ import annotations

from typing import Any, Protocol

from tsmrpm_bench.sim.config import SimConfig


class Scene(Protocol):
    """What a trial needs of an engine's scene (PyBullet's: `sim.scene.Scene`)."""

    config: SimConfig
    client: Any  # the engine's handle, which its renderer (`sim.render`, `sim.camera`) takes

    def build(self, nodes: Any, root_pose: Any, fixtures: Any = ()) -> None:
        """Load the world on the first call; place the arms at home, the rope lying at
        `nodes` held by nothing, and stand `fixtures`."""

    def step(self) -> None:
        """Advance the physics by one `config.time_step_s`."""

    @property
    def rope(self) -> Any:
        """The rope: its nodes, bodies and grasp points."""

    @property
    def root_arm(self) -> Any: ...

    @property
    def free_arm(self) -> Any: ...

    def close(self) -> None: ...

    def __enter__(self) -> Scene: ...

    def __exit__(self, *exc: object) -> None: ...
