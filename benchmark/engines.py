"""Simulation engines: the plug-in kind that builds the scene a trial runs in.

An engine has a `name` (the config's ``[simulation] engine``) and makes a scene for a
`sim.config.SimConfig` (`scene`). A scene is what `sim.execute.Run` drives: it builds the
world (the table, both arms, the rope placed in a state, the fixtures), steps the physics,
holds the rope and the arms, whose grasps, IK and nodes the run reads, and renders what a
camera sees. The built-ins are PyBullet's scene (`sim.scene.Scene`) and MuJoCo's
(`sim.mujoco_scene.MujocoScene`, with the `mujoco` extra).

A config without ``engine`` runs on `DEFAULT_ENGINE`, which its fingerprint leaves out, so that
the configs of earlier versions keep their `config_id`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from tsmrpm_bench.plugins import Registry
from tsmrpm_bench.sim.config import MAX_SEGMENTS, PYBULLET_MAX_SEGMENTS, SimConfig
from tsmrpm_bench.sim.engine import Scene

DEFAULT_ENGINE = SimConfig().engine
__all__ = [
    "DEFAULT_ENGINE",
    "ENGINES",
    "Engine",
    "MuJoCo",
    "PyBullet",
    "Scene",
    "open_scene",
    "register_engine",
]


@runtime_checkable
class Engine(Protocol):
    """The protocol of a simulation engine."""

    @property
    def name(self) -> str: ...

    @property
    def package(self) -> str:
        """The distribution that simulates (its version is in every run's provenance, and a
        Dask worker must have the client's)."""

    @property
    def renders(self) -> bool:
        """Whether its scene renders images headless (a camera's depth, the report's replays,
        `show`'s frames): its `camera_image` and `snapshot`."""

    @property
    def shows_window(self) -> bool:
        """Whether `scene(config, gui=True)` shows the scene in a window (`show --gui`)."""

    @property
    def max_segments(self) -> int:
        """The most segments of a rope it keeps right."""

    @property
    def own_settings(self) -> tuple[str, ...]:
        """The `SimConfig` settings only this engine uses ("solver_iterations",
        "rope.joint_damping"): a config of another engine that sets one is refused."""

    def scene(self, config: SimConfig, gui: bool = False) -> Scene:
        """A scene for `config` (a context manager with `close`), the world loaded on its
        first `build`; `gui` shows it in a window where the engine can."""


ENGINES: Registry[Engine] = Registry("engine")


def register_engine(engine: Engine) -> Engine:
    """Make `engine` available by its name to configs' ``[simulation] engine``."""
    if not isinstance(engine, Engine):
        raise TypeError(f"Expected an engine with `name` and `scene(config, gui)`, got {engine!r}.")
    return ENGINES.register(engine)


def open_scene(config: SimConfig, gui: bool = False) -> Scene:
    """A scene of `config`'s engine."""
    return ENGINES.get(config.engine).scene(config, gui)


def import_engine(config: SimConfig) -> None:
    """Import the package of `config`'s engine: ModuleNotFoundError where it is not
    installed."""
    import importlib

    importlib.import_module(ENGINES.get(config.engine).package)


def packages() -> tuple[str, ...]:
    """The distributions of the registered engines."""
    return tuple(dict.fromkeys(ENGINES.get(name).package for name in ENGINES.names()))


def import_quietly() -> None:
    """Import each engine's package with what it prints on import (PyBullet's build-time
    banner) sent to stderr, so that stdout holds only what the commands print."""
    import ctypes
    import importlib
    import sys

    for package in packages():
        if package in sys.modules:
            continue
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            os.dup2(2, 1)
            importlib.import_module(package)
            ctypes.CDLL(None).fflush(None)
        except (ImportError, OSError, AttributeError):
            pass
        finally:
            os.dup2(saved, 1)
            os.close(saved)


@dataclass(frozen=True)
class PyBullet:
    """PyBullet's multibody rope and the arms' URDF (`sim.scene.Scene`), DIRECT unless `gui`."""

    name: str = "pybullet"
    package: str = "pybullet"
    renders: bool = True
    shows_window: bool = True
    max_segments: int = PYBULLET_MAX_SEGMENTS
    # The settings only Bullet's solver and multibody use ([simulation] and [simulation.rope]).
    own_settings: tuple[str, ...] = (
        "solver_iterations",
        "solver_residual_threshold",
        "rope.bending_friction_nm",
        "rope.rolling_friction",
        "rope.spinning_friction",
        "rope.linear_damping",
        "rope.angular_damping",
    )

    def scene(self, config: SimConfig, gui: bool = False) -> Scene:
        from tsmrpm_bench.sim import scene

        return scene.Scene(config, gui=gui)


# MuJoCo chooses its OpenGL when first imported (by `import_quietly` too): headless, EGL.
os.environ.setdefault("MUJOCO_GL", "egl")


@dataclass(frozen=True)
class MuJoCo:
    """MuJoCo's rope of rigid segments on ball joints and the arms' kinematics from the URDF
    (`sim.mujoco_scene.MujocoScene`), headless."""

    name: str = "mujoco"
    package: str = "mujoco"
    renders: bool = True  # offscreen, through Mesa's EGL (sim.mujoco_render)
    shows_window: bool = False
    max_segments: int = MAX_SEGMENTS
    own_settings: tuple[str, ...] = ()

    def scene(self, config: SimConfig, gui: bool = False) -> Scene:
        from tsmrpm_bench.sim import mujoco_scene

        return mujoco_scene.MujocoScene(config, gui=gui)


register_engine(PyBullet())
register_engine(MuJoCo())
