"""Input checks shared by the public functions: convert once, check once, name the argument.

The rule: a public function either computes finitely or raises, naming the argument. It takes
what it can compute with, and rejects the rest at the entry:

- Arrays: a real numeric dtype (integer or floating; bool, complex, strings and objects are
  refused rather than silently converted: a complex array would lose its imaginary part),
  finite, every entry of magnitude at most `MAX_MAGNITUDE`.
- Scalars: a real number (int, float or a numpy real scalar; not bool, not a string), finite,
  of the right sign, of magnitude at most `MAX_MAGNITUDE` (a fit's weights instead have a
  bound relative to the source's size, `tsmrpm.tps.check_fit_scales`: lambda is in
  length^2).
- Settings of a config: the same for its numbers (positive ones also at least
  `MIN_POSITIVE`), and every count between a minimum and a stated maximum.
- A config is an instance of its class (TypeError otherwise); everything else is ValueError.

What the bounds cannot foresee, because it depends on how the arguments combine (a target a
1e200 source radii away, a huge lambda over a tiny cloud), is caught where a result is made:
a non-finite result raises ValueError naming the arguments instead of being returned.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np

SUPPORTED_DIMS = (2, 3)

# Largest magnitude of any coordinate, scalar or setting. The TPS kernel sigma(r) = r^2 log r
# squares distances: two points with coordinates in [-B, B]^3 are at most 2 sqrt(3) B apart,
# and for B = 1e150 sigma is at most (3.5e150)^2 ln(3.5e150) = 4.2e303, a factor 4e4 below the
# largest double (1.8e308). Squared distances, RMS radii and norms are finite with the same
# margin (room for sums over tens of thousands of points); 1e153 would overflow the kernel.
MAX_MAGNITUDE = 1e150
# Smallest positive setting, and smallest RMS radius of a cloud that is rescaled to unit size:
# ratios of two settings (T_min / T0) stay above 1e-300 and squares of radii do not underflow.
MIN_POSITIVE = 1.0 / MAX_MAGNITUDE


def as_real_array(value, name: str, maximum: float = MAX_MAGNITUDE) -> np.ndarray:
    """`value` as a float array, any shape: real numeric, finite and |entry| <= `maximum`.

    A float64 array is returned as it is (no copy); integer and other floating arrays are
    converted to float64. Anything else raises ValueError naming `name`.
    """
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # ragged sequences, objects numpy cannot take
        raise ValueError(
            f"Expected `{name}` to be a real numeric array, got a {type(value).__name__} of "
            "uneven or non-numeric entries."
        ) from None
    if array.dtype.kind not in "iuf":
        raise ValueError(
            f"Expected `{name}` to be a real numeric array, got {_describe(value, array)}."
        )
    array = array.astype(float, copy=False)
    check_finite_array(array, name, maximum)
    return array


def check_finite_array(array: np.ndarray, name: str, maximum: float = MAX_MAGNITUDE) -> None:
    """Raise ValueError naming `name` unless every entry of float `array` is finite and at most
    `maximum` in magnitude."""
    if not np.all(np.isfinite(array)):
        raise ValueError(f"Expected `{name}` to contain only finite values.")
    if array.size and np.max(np.abs(array)) > maximum:
        raise ValueError(
            f"Expected `{name}` to have entries of magnitude at most {maximum:g}, got "
            f"{np.max(np.abs(array)):.3g}: the TPS kernel squares distances, which would "
            "overflow. Express the data in other units."
        )


def _describe(value, array: np.ndarray) -> str:
    if array.dtype.kind in "US":
        return "strings"
    if array.dtype.kind == "O":
        return type(value).__name__ if array.ndim == 0 else "an array of Python objects"
    return array.dtype.name


def as_points(
    value, name: str, dim: int | None = None, min_points: int = 1, maximum: float = MAX_MAGNITUDE
) -> np.ndarray:
    """`value` as a finite float array of shape (N, dim); else ValueError naming `name`.

    The entries must satisfy the rule of `as_real_array` (|coordinate| <= `maximum`).
    """
    points = as_real_array(value, name, maximum=math.inf)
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
    check_finite_array(points, name, maximum)
    return points


def as_array(
    value, name: str, shape: tuple[int | None, ...], maximum: float = MAX_MAGNITUDE
) -> np.ndarray:
    """Return `value` as a finite float array whose shape matches `shape` (None = any size).

    The entries must satisfy the rule of `as_real_array` (|entry| <= `maximum`).
    """
    array = as_real_array(value, name, maximum=math.inf)
    matches = array.ndim == len(shape) and all(
        want is None or want == got for want, got in zip(shape, array.shape, strict=False)
    )
    if not matches:
        pretty = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"Expected `{name}` to have shape {pretty}, got {array.shape}.")
    check_finite_array(array, name, maximum)
    return array


def is_real_number(value) -> bool:
    """Whether `value` is a real number: int, float, a numpy real scalar or 0-d array; not bool."""
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real)


def _as_float(value) -> float:
    """float(value) for a real number (inf for an int beyond the doubles), else NaN."""
    if not is_real_number(value):
        return math.nan
    try:
        return float(value)
    except OverflowError:
        return math.inf


def as_scalar(
    value,
    name: str,
    minimum: float | None = None,
    exclusive: bool = False,
    maximum: float = MAX_MAGNITUDE,
) -> float:
    """`value` as a float: a finite real number >= `minimum` (> with `exclusive`) and of
    magnitude at most `maximum`; else ValueError naming `name`, e.g.
    "Expected `regularization` to be a finite number >= 0, got 'a'."
    """
    wanted = "a finite number"
    if minimum is not None:
        wanted += f" {'>' if exclusive else '>='} {minimum:g}"
    number = _as_float(value)
    in_range = math.isfinite(number) and (
        minimum is None or (number > minimum if exclusive else number >= minimum)
    )
    if not in_range:
        raise ValueError(f"Expected `{name}` to be {wanted}, got {value!r}.")
    if abs(number) > maximum:
        raise ValueError(
            f"Expected `{name}` to be {wanted} and at most {maximum:g}, got {value!r}."
        )
    return number


def as_count(value, name: str, minimum: int, maximum: int) -> int:
    """`value` as an int in [`minimum`, `maximum`] (an int or numpy integer, not bool); else
    ValueError naming `name`."""
    if (
        isinstance(value, bool | np.bool_)
        or not isinstance(value, int | np.integer)
        or not minimum <= value <= maximum
    ):
        raise ValueError(
            f"Expected `{name}` to be an integer in [{minimum}, {maximum}], got {value!r}."
        )
    return int(value)


def as_config(value, cls: type, name: str = "config"):
    """`value` itself if it is an instance of `cls`; else TypeError naming `name` and `cls`."""
    if isinstance(value, cls):
        return value
    hint = f"; use {cls.__name__}(**values)" if isinstance(value, Mapping) else ""
    raise TypeError(
        f"Expected `{name}` to be an instance of {cls.__name__}, got {type(value).__name__}{hint}."
    )


def check_config_fields(
    config,
    positive=(),
    non_negative=(),
    integers: dict[str, int | tuple[int, int]] | None = None,
    maximum: float = MAX_MAGNITUDE,
) -> None:
    """Raise ValueError naming `Class.field` for the first field of `config` out of range.

    positive : fields that must be finite numbers in [1 / maximum, maximum];
    non_negative : finite numbers in [0, maximum];
    integers : {field: minimum} or {field: (minimum, largest)} for fields that must be
    integers in that range.
    """
    owner = type(config).__name__
    for names, least in ((positive, 1.0 / maximum), (non_negative, 0.0)):
        for name in names:
            value = getattr(config, name)
            if not least <= _as_float(value) <= maximum:  # False for NaN
                raise ValueError(
                    f"{owner}.{name} must be a finite number in [{least:g}, {maximum:g}], "
                    f"got {value!r}."
                )
    for name, limits in (integers or {}).items():
        minimum, largest = limits if isinstance(limits, tuple) else (limits, None)
        value = getattr(config, name)
        if (
            isinstance(value, bool | np.bool_)
            or not isinstance(value, int | np.integer)
            or value < minimum
            or (largest is not None and value > largest)
        ):
            wanted = f">= {minimum}" if largest is None else f"in [{minimum}, {largest}]"
            raise ValueError(f"{owner}.{name} must be an integer {wanted}, got {value!r}.")


def first_non_finite(record, prefix: str = "") -> str | None:
    """Name of the first field of dataclass `record` (nested dataclasses included) that holds a
    non-finite number, or None when all are finite."""
    for field in record.__dataclass_fields__:
        value = getattr(record, field)
        if hasattr(value, "__dataclass_fields__"):
            found = first_non_finite(value, f"{prefix}{field}.")
            if found is not None:
                return found
        elif isinstance(value, np.ndarray | float | np.floating) and not np.all(np.isfinite(value)):
            return prefix + field
    return None


def check_field_ranges(config, ranges: dict[str, tuple[float, float]]) -> None:
    """Raise ValueError naming `Class.field` for the first field of `config` outside its
    closed range {field: (low, high)} (fields already checked to be finite numbers)."""
    owner = type(config).__name__
    for name, (low, high) in ranges.items():
        value = getattr(config, name)
        if not low <= value <= high:
            raise ValueError(f"{owner}.{name} must lie in [{low:g}, {high:g}], got {value!r}.")
