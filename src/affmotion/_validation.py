"""Checks at the public boundary.

Each ``check_*`` converts its argument to a float64 array, validates it and
returns what it checked, so that callers go on with exactly the checked value.
Messages name the argument, what was expected and what came.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .errors import InputError


def _shape_text(shape: tuple[int | str | None, ...]) -> str:
    return "(" + ", ".join("…" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def check_array(
    value: ArrayLike,
    name: str,
    *,
    ndim: int | None = None,
    shape: tuple[int | None, ...] | None = None,
    finite: bool = True,
) -> np.ndarray:
    """Convert ``value`` to a float64 array and check its shape and values.

    Parameters
    ----------
    value : array-like
        What the user gave.
    name : str
        The argument's name, used in messages.
    ndim : int, optional
        Required number of dimensions.
    shape : tuple of int or None, optional
        Required shape; ``None`` entries match any length.
    finite : bool, default True
        Reject NaN and infinite entries.

    Returns
    -------
    array : ndarray
        The checked float64 array (a copy when ``value`` was not float64).

    Raises
    ------
    InputError
        When the value is not numeric, has the wrong shape, or is not finite.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InputError(f"Expected `{name}` to be a numeric array, got {type(value).__name__}.") from error
    if shape is not None:
        ndim = len(shape)
    if ndim is not None and array.ndim != ndim:
        want = _shape_text(shape) if shape is not None else f"{ndim} dimensions"
        raise InputError(f"Expected `{name}` to have shape {want}, got {array.shape}.")
    if shape is not None and any(s is not None and s != a for s, a in zip(shape, array.shape)):
        raise InputError(f"Expected `{name}` to have shape {_shape_text(shape)}, got {array.shape}.")
    if finite and not np.all(np.isfinite(array)):
        raise InputError(f"`{name}` contains NaN or infinite values.")
    return array


def check_increasing(values: np.ndarray, name: str) -> np.ndarray:
    """Require strictly increasing values (no repeats)."""
    steps = np.diff(values)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise InputError(
            f"Expected `{name}` to be strictly increasing, got {name}[{i}] = {values[i]!r} "
            f"and {name}[{i + 1}] = {values[i + 1]!r}."
        )
    return values


def check_choice(value: str, name: str, choices: tuple[str, ...]) -> str:
    """Require ``value`` to be one of ``choices``."""
    if not isinstance(value, str) or value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise InputError(f"Expected `{name}` to be one of {options}, got {value!r}.")
    return value


def check_positive_int(value: int, name: str, *, minimum: int = 0) -> int:
    """Require an integer ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InputError(f"Expected `{name}` to be an integer >= {minimum}, got {value!r}.")
    return int(value)


def check_in_domain(t: ArrayLike, domain: tuple[float, float], name: str = "t") -> np.ndarray:
    """Parameters inside ``domain``, with rounding-level excursions clipped back in.

    Raises
    ------
    InputError
        When a value lies outside the domain by more than rounding.
    """
    x = check_array(t, name)
    lo, hi = domain
    slack = 1e-12 * max(1.0, hi - lo, abs(lo), abs(hi))
    if x.size and (np.min(x) < lo - slack or np.max(x) > hi + slack):
        raise InputError(
            f"Expected `{name}` inside the domain [{lo:g}, {hi:g}], got values in [{np.min(x):g}, {np.max(x):g}]."
        )
    return np.clip(x, lo, hi)


_MOTION_METHODS = ("__call__", "linear", "translation")
_MOTION_ATTRIBUTES = ("domain", "dim")


def check_motion(motion: object, name: str = "motion", *, dims: tuple[int, ...] | None = None) -> object:
    """Require the motion protocol (:class:`affmotion.Motion`) with a sound domain and dimension.

    Parameters
    ----------
    motion : object
        Needs ``domain`` (finite a < b), ``dim`` (a positive integer) and the
        callables ``linear(t, nu)`` and ``translation(t, nu)``, and be callable itself
        (``motion(t, nu)``: homogeneous matrices). A class is not a motion.
    name : str
        The argument's name, used in messages.
    dims : tuple of int, optional
        The dimensions allowed (e.g. ``(2, 3)`` for the exporters).

    Returns
    -------
    motion : object
        The same object.

    Raises
    ------
    InputError
        Naming what the object lacks, or what is wrong with its domain or dimension.
    """
    missing = [a for a in _MOTION_METHODS if isinstance(motion, type) or not callable(getattr(motion, a, None))]
    missing += [a for a in _MOTION_ATTRIBUTES if not hasattr(motion, a)]
    if missing:
        raise InputError(
            f"Expected `{name}` to be a motion (affmotion.Motion: callable as motion(t, nu), with linear(t, nu), "
            f"translation(t, nu), domain and dim), got {type(motion).__name__}, which lacks {', '.join(missing)}."
        )
    try:
        lo, hi = (float(x) for x in motion.domain)
    except (TypeError, ValueError) as error:
        raise InputError(f"Expected `{name}.domain` to be a pair (a, b), got {motion.domain!r}.") from error
    if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
        raise InputError(f"Expected `{name}.domain` = (a, b) with finite a < b, got ({lo}, {hi}).")
    dim = motion.dim
    if isinstance(dim, bool) or not isinstance(dim, int | np.integer) or dim < 1:
        raise InputError(f"Expected `{name}.dim` to be a positive integer, got {dim!r}.")
    if dims is not None and dim not in dims:
        allowed = " or ".join(str(d) for d in dims)
        raise InputError(f"Expected `{name}` to act in {allowed} dimensions, got {dim}.")
    return motion
