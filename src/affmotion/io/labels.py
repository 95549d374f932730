"""Names asked for and names a file has: "did you mean" hints that see through subject prefixes, and duplicates.

Motion-capture software often writes a marker or joint name with the subject's
name before it (Vicon: ``Daphnee:ASISr``), so the name a user types (``ASISr``)
differs from the file's by a prefix, which plain string similarity ranks
poorly. :func:`suggestions` looks for such names first, then for names equal
but for case, then for close spellings (of the whole name and of the name
without its prefix).

Examples
--------
>>> from affmotion.io.labels import duplicates, suggestions
>>> suggestions("ASISr", ["Daphnee:ASISl", "Daphnee:ASISr", "boite:avant"])
['Daphnee:ASISr', 'Daphnee:ASISl']
>>> suggestions("Other:ASISr", ["Daphnee:ASISr"])
['Daphnee:ASISr']
>>> suggestions("rasi", ["RASI", "LASI"])
['RASI', 'LASI']
>>> duplicates(["A", "B", "A", "C", "B"])
['A', 'B']
"""

from __future__ import annotations

import difflib
from collections import Counter
from collections.abc import Iterable, Sequence

__all__ = ["bare", "did_you_mean", "duplicates", "suggestions"]

_PREFIX_SEPARATORS = (":", "|")


def bare(name: str) -> str:
    """The name without a subject prefix (the part after the last ``:`` or ``|``)."""
    cut = max(name.rfind(sep) for sep in _PREFIX_SEPARATORS)
    return name[cut + 1 :] if cut >= 0 else name


def suggestions(name: str, known: Sequence[str], n: int = 3) -> list[str]:
    """The known names closest to ``name``, best first, at most ``n``.

    Parameters
    ----------
    name : str
        The name asked for.
    known : sequence of str
        The names there are.
    n : int, default 3

    Returns
    -------
    list of str
        First the names equal to ``name`` but for a subject prefix (on either
        side) or for case, then close spellings of the whole name and of the
        name without its prefix; empty when nothing is close.
    """
    found: list[str] = []

    def add(names: Iterable[str]) -> None:
        found.extend(k for k in names if k not in found)

    target = bare(name)
    add(k for k in known if bare(k) == target)
    add(k for k in known if bare(k).lower() == target.lower())
    add(difflib.get_close_matches(name, list(known), n=n))
    bares: dict[str, list[str]] = {}
    for k in known:
        bares.setdefault(bare(k), []).append(k)
    for close in difflib.get_close_matches(target, list(bares), n=n):
        add(bares[close])
    lowered = {k.lower(): k for k in known}
    add(lowered[c] for c in difflib.get_close_matches(name.lower(), list(lowered), n=n))
    return found[:n]


def did_you_mean(name: str, known: Sequence[str], n: int = 3) -> str:
    """The hint `` (did you mean A, B?)`` for an unknown ``name``, or an empty string."""
    close = suggestions(name, known, n)
    return f" (did you mean {', '.join(close)}?)" if close else ""


def duplicates(names: Iterable[str]) -> list[str]:
    """The names that occur more than once, in the order of their first occurrence."""
    counts = Counter(names)
    return [name for name, count in counts.items() if count > 1]
