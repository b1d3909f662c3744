"""Shared checks of user input: real finite arrays, positive finite numbers, counted nouns.

Every check raises the :class:`~lagcons.errors.LagconsError` subclass its caller
chooses (``InvalidArgumentError`` by default), with a message that names the
argument, the offending value (or its dtype, shape or first bad entry) and what
would have been accepted.

Complex, boolean, object, string and date arrays are refused rather than cast:
``np.asarray(1j, dtype=float)`` only warns and drops the imaginary part, and
``np.asarray(True, dtype=float)`` silently gives 1.0.
"""

from __future__ import annotations

import contextlib
import math
import numbers
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from .errors import InvalidArgumentError, LagconsError, ShapeError

__all__ = ["real_array", "positive_number", "plural", "blame"]

_KIND_NAMES = {
    "b": "boolean",
    "c": "complex",
    "O": "object",
    "U": "string",
    "S": "bytes",
    "M": "datetime",
    "m": "timedelta",
    "V": "structured",
}
#: Arrays of at most this many entries are printed in full in messages.
_SHOWN = 12


def is_integer(value: object, minimum: int) -> bool:
    """Whether ``value`` is an integer (Python or numpy, not a bool) >= ``minimum``."""
    return (
        not isinstance(value, bool)
        and isinstance(value, (int, np.integer))
        and int(value) >= minimum
    )


def plural(count: int, noun: str, many: str | None = None) -> str:
    """``"1 robot"``, ``"2 robots"``; ``many`` for irregular plurals (``"switches"``)."""
    return f"{count:,} {noun if count == 1 else (many or noun + 's')}"


@contextlib.contextmanager
def blame(argument: str) -> Iterator[None]:
    """Tag a :class:`LagconsError` raised inside with the ``argument`` at fault.

    An error that already names its argument keeps it (the innermost tag wins).
    """
    try:
        yield
    except LagconsError as exc:
        if exc.argument is None:
            exc.argument = argument
        raise


def _shape_text(shape: Sequence[int | None]) -> str:
    parts = ["any" if s is None else str(s) for s in shape]
    return f"({parts[0]},)" if len(parts) == 1 else f"({', '.join(parts)})"


def _first_non_real(flat: np.ndarray) -> tuple[int, Any] | None:
    """Index and value of the first entry of an object array that is not a real number."""
    for k, item in enumerate(flat.tolist()):
        if isinstance(item, (bool, np.bool_)) or not isinstance(item, numbers.Real):
            return k, item
    return None


def _index_text(shape: tuple[int, ...], flat_index: int) -> str:
    if not shape:
        return ""
    return "[" + ", ".join(str(int(i)) for i in np.unravel_index(flat_index, shape)) + "]"


def real_array(
    value: Any,
    name: str,
    *,
    shape: Sequence[int | None] | None = None,
    expected: str | None = None,
    hint: str = "",
    broadcast_scalar: bool = False,
    finite: bool = True,
    error: type[LagconsError] = InvalidArgumentError,
    shape_error: type[LagconsError] | None = None,
    unit: str = "",
) -> np.ndarray:
    """``value`` as a float64 array, refusing non-real, mis-shaped or non-finite input.

    Parameters
    ----------
    value:
        What the user gave: a number, a (nested) sequence or an array of real numbers.
    name:
        The argument's name, as the message should print it (``"q0"``).
    shape:
        The required shape; ``None`` entries accept any length. ``None``: any shape.
    expected:
        How to print the required shape (default: the tuple, ``(6, 2)``).
    hint:
        Appended to the shape message (``": one row per robot, one column per joint"``).
    broadcast_scalar:
        Accept a scalar and repeat it to ``shape`` (which must then be fully given).
    finite:
        Refuse NaN and infinities (naming the first such entry).
    error, shape_error:
        Exception classes for a bad value and for a bad shape (default ``error``
        for both when ``error`` is given, else ``InvalidArgumentError`` and ``ShapeError``).
    unit:
        The unit, for messages (``"rad"``).

    Returns
    -------
    numpy.ndarray
        float64 (a new array unless ``value`` already was a float64 array).
    """
    if shape_error is None:
        shape_error = ShapeError if error is InvalidArgumentError else error
    in_unit = f" [{unit}]" if unit else ""
    wanted = "real numbers" if shape is None else f"real numbers of shape {_shape_text(shape)}"
    if isinstance(value, np.ndarray) and value.dtype == np.float64:
        arr = value
    else:
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError) as exc:  # ragged nested lists
            raise error(
                f"{name} is not a rectangular array of numbers ({exc})",
                value=value,
                valid=wanted + in_unit,
            ) from None
        kind = raw.dtype.kind
        if kind not in "fiu":
            what = _KIND_NAMES.get(kind, "non-numeric")
            bad: tuple[int, Any] | None = None
            if kind == "O":
                bad = _first_non_real(raw.reshape(-1))
                if bad is None:
                    try:
                        raw = raw.astype(np.float64)
                    except (TypeError, ValueError, OverflowError):
                        bad = (0, raw.reshape(-1)[0] if raw.size else None)
            elif kind in "USMmV" and raw.size:
                bad = (0, raw.reshape(-1)[0].item())
            if kind == "O" and bad is None:
                pass  # numbers stored as objects (Fraction, Decimal, ...): converted
            else:
                if bad is not None:
                    entry = f"{name}{_index_text(raw.shape, bad[0])} = {bad[1]!r}"
                    dtype = str(raw.dtype)
                    why = f"{entry} is not a number (dtype {dtype}"
                    why += ")" if dtype == what else f", {what})"
                else:
                    why = f"it is {what} (dtype {raw.dtype})"
                tip = ""
                if kind == "c":
                    tip = "; use np.real(...) if the imaginary part is meant to be dropped"
                raise error(
                    f"{name} cannot be read as real numbers: {why}; expected {wanted}{in_unit}"
                    + tip,
                    value=value,
                    valid=wanted + in_unit,
                )
        arr = np.asarray(raw, dtype=np.float64)
    if broadcast_scalar and arr.ndim == 0 and shape is not None:
        arr = np.full(tuple(int(s) for s in shape if s is not None), float(arr))
    if shape is not None and (
        arr.ndim != len(shape)
        or any(want is not None and got != want for got, want in zip(arr.shape, shape))
    ):
        raise shape_error(
            f"{name} has shape {arr.shape}, expected {expected or _shape_text(shape)}{hint}",
            value=arr.shape,
            valid=tuple(shape),
        )
    if finite:
        bad_mask = ~np.isfinite(arr)
        if bad_mask.any():
            k = int(np.flatnonzero(bad_mask.reshape(-1))[0])
            entry = arr.reshape(-1)[k]
            where = _index_text(arr.shape, k)
            listing = f" ({name} = {arr.tolist()})" if 1 < arr.size <= _SHOWN else ""
            raise error(
                f"{name}{where} is {entry}{listing}: values must be finite{in_unit}",
                value=float(entry),
                valid=f"finite {wanted}{in_unit}",
            )
    return arr


def positive_number(
    value: Any,
    name: str,
    *,
    unit: str = "",
    error: type[LagconsError] = InvalidArgumentError,
    allow_zero: bool = False,
) -> float:
    """``value`` as a float, refusing anything but a finite real number > 0 (>= 0 with
    ``allow_zero``): booleans, strings, complex numbers, arrays, NaN and infinities too."""
    in_unit = f" [{unit}]" if unit else ""
    bound = ">= 0" if allow_zero else "> 0"
    number: float | None = None
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        number = float(value)
    elif isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "fiu":
        number = float(value)
    if number is None:
        kind = type(value).__name__
        raise error(
            f"{name} = {value!r} ({kind}) is not a real number; expected a finite number "
            f"{bound}{in_unit}",
            value=value,
            valid=f"{name} {bound}",
        )
    if not (math.isfinite(number) and (number >= 0 if allow_zero else number > 0)):
        raise error(
            f"{name} = {value!r} is not a finite number {bound}{in_unit}",
            value=value,
            valid=f"finite {name} {bound}",
        )
    return number
