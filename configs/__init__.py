"""The benchmark's configs, shipped with the package and addressable by name."""

from pathlib import Path

CONFIGS_DIR = Path(__file__).resolve().parent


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
