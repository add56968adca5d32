"""Robot and scene description files (URDF) for the PyBullet benchmark."""

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent

__all__ = ["ASSETS_DIR", "arm_urdf", "table_urdf"]


def arm_urdf() -> str:
    """Absolute path of the FANUC LR Mate 200iD/7L-class arm URDF."""
    return str(ASSETS_DIR / "lrmate200id7l" / "lrmate200id7l.urdf")


def table_urdf() -> str:
    """Absolute path of the static table URDF."""
    return str(ASSETS_DIR / "table" / "table.urdf")
