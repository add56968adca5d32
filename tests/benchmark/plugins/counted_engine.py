"""A simulation engine from outside the package: PyBullet's scene under another name, counting
the scenes it opens, so that a test sees a trial's scene come from the config's engine."""

from dataclasses import dataclass

from tsmrpm_bench.engines import PyBullet, register_engine
from tsmrpm_bench.sim.scene import Scene

OPENED: list[str] = []


@dataclass(frozen=True)
class CountedPyBullet(PyBullet):
    name: str = "counted-pybullet"

    def scene(self, config, gui=False):
        OPENED.append(config.engine)
        return Scene(config, gui=gui)


register_engine(CountedPyBullet())
