"""Input checks shared by the public functions: convert once, check once, name the argument."""

from __future__ import annotations

import numpy as np

SUPPORTED_DIMS = (2, 3)


def as_points(value, name: str, dim: int | None = None, min_points: int = 1) -> np.ndarray:
    """`value` as a finite float array of shape (N, dim); else ValueError naming `name`."""
    points = np.asarray(value, dtype=float)
    expected = f"(N, {dim})" if dim is not None else "(N, 2) or (N, 3)"
    if points.ndim != 2:
        raise ValueError(f"Expected `{name}` to have shape {expected}, got {points.shape}.")
    if dim is None and points.shape[1] not in SUPPORTED_DIMS:
        raise ValueError(f"Expected `{name}` to have shape {expected}, got {points.shape}.")
    if dim is not None and points.shape[1] != dim:
        raise ValueError(f"Expected `{name}` to have shape {expected}, got {points.shape}.")
    if points.shape[0] < min_points:
        raise ValueError(
            f"Expected `{name}` to have at least {min_points} points, got {points.shape[0]}."
        )
    if not np.all(np.isfinite(points)):
        raise ValueError(f"Expected `{name}` to contain only finite values.")
    return points


def as_array(value, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """Return `value` as a finite float array whose shape matches `shape` (None = any size)."""
    array = np.asarray(value, dtype=float)
    matches = array.ndim == len(shape) and all(
        want is None or want == got for want, got in zip(shape, array.shape, strict=False)
    )
    if not matches:
        pretty = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"Expected `{name}` to have shape {pretty}, got {array.shape}.")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Expected `{name}` to contain only finite values.")
    return array


def check_config_fields(
    config, positive=(), non_negative=(), integers: dict[str, int] | None = None
) -> None:
    """Raise ValueError naming `Class.field` for the first field of `config` out of range.

    positive : fields that must be finite numbers > 0; non_negative : finite numbers >= 0;
    integers : {field: minimum} for fields that must be integers >= minimum.
    """
    owner = type(config).__name__
    for names, bound, holds in (
        (positive, "> 0", np.greater),
        (non_negative, ">= 0", np.greater_equal),
    ):
        for name in names:
            value = getattr(config, name)
            ok = isinstance(value, int | float | np.number) and not isinstance(value, bool)
            if not (ok and np.isfinite(value) and holds(value, 0)):
                raise ValueError(f"{owner}.{name} must be a finite number {bound}, got {value!r}.")
    for name, minimum in (integers or {}).items():
        value = getattr(config, name)
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
            raise ValueError(f"{owner}.{name} must be an integer >= {minimum}, got {value!r}.")
