"""The exceptions affmotion raises, so that callers branch on types, never on message text.

``InputError`` (also a ``ValueError``) means that what the caller gave cannot be used:
wrong shapes, NaN, non-increasing times, an unknown option, a malformed file
(``FileFormatError``). ``ComputationError`` (also a ``RuntimeError``) means that the
input was acceptable but a computation on it failed: keyframe conditions that turn out
dependent, a Hessian that cannot be factorised, a motion that a format cannot carry.
The command line maps the first to exit code 2 and the second to exit code 1.

Examples
--------
>>> import numpy as np
>>> from affmotion import InputError, Keyframes
>>> try:
...     Keyframes(linear=[np.eye(2)])
... except InputError as error:
...     print(error)
Expected at least 2 keyframes, got 1.
"""

from __future__ import annotations

__all__ = ["AffmotionError", "ComputationError", "FileFormatError", "InputError"]


class AffmotionError(Exception):
    """Base class of every error affmotion raises on purpose."""


class InputError(AffmotionError, ValueError):
    """What the caller gave cannot be used; the message names the argument and what was expected."""


class FileFormatError(InputError):
    """A file that cannot be read as what it claims to be; the message names the file and the field."""


class ComputationError(AffmotionError, RuntimeError):
    """Acceptable input on which a computation failed; the message says what failed and what to try."""
