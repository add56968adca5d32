"""The benchmark's configs, shipped with the package and addressable by name."""

from pathlib import Path

CONFIGS_DIR = Path(__file__).resolve().parent

# The Gymnasium environments of shipped configs (`tsmrpm_bench.envs` registers them): id ->
# (config, max_episode_steps: 5 times the demonstration's actions, its waypoints and the action
# that begins each of its steps; a test holds them to the demonstrations).
ENVIRONMENTS = {
    "tsmrpm/Straighten-v1": ("paper", 55),
    "tsmrpm/Wind-v1": ("wind", 55),
    "tsmrpm/Loop-v1": ("loop", 150),
}
LEGACY_ENVIRONMENTS = {  # the deprecated id -> the id that replaces it
    "tsmrpm/Straighten-v0": "tsmrpm/Straighten-v1",
    "tsmrpm/Wind-v0": "tsmrpm/Wind-v1",
    "tsmrpm/Loop-v0": "tsmrpm/Loop-v1",
}


def names() -> list[str]:
    """The shipped configs' names (a file's stem: "paper", "smoke", ...)."""
    return sorted(path.stem for path in CONFIGS_DIR.glob("*.toml"))


def resolve(name_or_path: str | Path) -> Path:
    """A config's file: a path as given if it names a file, else the shipped config of that
    name ("paper" or "paper.toml"); raises FileNotFoundError naming the choices."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = CONFIGS_DIR / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if path.parent == Path(".") and shipped.is_file():
        return shipped
    raise FileNotFoundError(
        f"{name_or_path}: no such config file, and no shipped config of that name "
        f"(shipped: {', '.join(names())})"
    )
