"""Standing a task's fixtures (plain records of `sim.records`) in a PyBullet client."""

from __future__ import annotations

import pybullet as p
from tsmrpm_bench.sim.looks import color_body
from tsmrpm_bench.sim.records import Cylinder


def add_fixture(client: int, fixture: Cylinder) -> int:
    """Create `fixture` in PyBullet client `client`; returns its body id."""
    shape = p.createCollisionShape(
        p.GEOM_CYLINDER, radius=fixture.radius_m, height=fixture.height_m, physicsClientId=client
    )
    body = p.createMultiBody(
        0.0,
        shape,
        -1,  # drawn by its collision shape (sim.looks)
        basePosition=[fixture.x_m, fixture.y_m, fixture.height_m / 2],
        physicsClientId=client,
    )
    color_body(client, body, [-1], (0.1, 0.3, 0.9, 1.0))
    return body
