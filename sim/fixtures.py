"""Static fixtures a task stands in the scene, given as data: the scene knows no task."""

from __future__ import annotations

from dataclasses import dataclass

import pybullet as p
from tsmrpm_bench.sim.looks import color_body

from tsmrpm._validation import check_config_fields


@dataclass(frozen=True)
class Cylinder:
    """A static vertical cylinder standing on the table (e.g. the winding task's shaft).

    Attributes
    ----------
    x_m, y_m : float
        Where its axis meets the table.
    radius_m, height_m : float
        Its size.
    """

    x_m: float
    y_m: float
    radius_m: float
    height_m: float

    def __post_init__(self):
        check_config_fields(self, positive=("radius_m", "height_m"))

    def add(self, client: int) -> int:
        """Create the cylinder in PyBullet client `client`; returns its body id."""
        shape = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=self.radius_m, height=self.height_m, physicsClientId=client
        )
        body = p.createMultiBody(
            0.0,
            shape,
            -1,  # drawn by its collision shape (sim.looks)
            basePosition=[self.x_m, self.y_m, self.height_m / 2],
            physicsClientId=client,
        )
        color_body(client, body, [-1], (0.1, 0.3, 0.9, 1.0))
        return body
