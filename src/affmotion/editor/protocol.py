"""What the browser editor's messages do: a synchronous protocol over an :class:`~affmotion.EditSession`.

The web server (:mod:`affmotion.editor.server`) only moves JSON between the
page and :class:`Editor`; everything that decides — validation, the session,
which paths may be written — is here, testable without a network or browser.

Messages from the page (JSON objects, ``type`` says which):

========================  ===========================================================
``move``                  ``index``, ``matrix`` (d+1 × d+1), or ``indices`` and
                          ``matrices`` (several at once); ``drag``: continues a drag
``retime``                ``index``, ``t`` (strictly between its neighbours' times);
                          ``drag``: continues a drag of the same time handle
``insert``                ``t``; ``matrix`` optional (default: the motion's pose at t)
``remove``                ``index``
``configure``             ``order`` (1: R, 2: R*), ``energy`` (weight >= 0), ``knots_per_interval``
``undo``, ``redo``
``save``                  ``what`` ("keyframes" or "motion"), ``path``; ``overwrite``
``export``                ``path`` (a suffix of :func:`affmotion.export.export_file`); ``overwrite``
``state``                 ask for the whole state again
========================  ===========================================================

Each gets one reply: ``state``, ``saved`` (``path``), ``confirm`` (the file
exists and was not written by this session: send the message again with
``overwrite: true`` to replace it), or ``error`` (``message``; the session is
unchanged). Every reply echoes the message's ``seq``; no message, however
malformed, gets anything else.

A ``state`` carries the motion as its B-spline (``knots``, ``degree``,
``coefficients`` (n, d, d+1)) for the page to evaluate where it draws. With
``full: false`` it carries only what changed since the last state sent
(:meth:`Editor.update`): ``changed`` keyframes ``{index: matrix}`` and a
``patch`` of consecutive coefficients ``{first, coefficients}`` — after a move
on many keyframes only a window of control points changes
(:meth:`affmotion.EditSession.move` with ``settle=False``), and the whole
problem is finished afterwards (:meth:`Editor.settle`).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import check_array, check_choice, check_number, check_positive_int
from ..errors import AffmotionError, InputError
from ..io import Scene, check_not_input, keyframes_to_json, motion_to_json, write_atomic
from ..model.shapes import Shape
from ..objectives.base import Objective
from ..objectives.energy import Energy, unit_cube_corners
from ..objectives.rigidity import Rigidity
from ..solve.edit_session import EditSession

__all__ = ["MAX_KEYFRAMES", "MAX_KNOTS_PER_INTERVAL", "Editor", "recovery_path"]

MAX_KNOTS_PER_INTERVAL = 8
# The editor starts (the whole pipeline) in about 2.5 s per thousand keyframes and sends the page the
# whole motion after every structural edit (about 0.2 MB per thousand keyframes in 3D); beyond this
# many, loading and every insert, remove or retime would take minutes.
MAX_KEYFRAMES = 10_000
# Moves on more keyframes than this re-optimise a window around the move at once and the whole
# problem afterwards (EditSession.move(..., settle=False), Editor.settle); fewer are settled at once.
WINDOW_FROM = 64
# A message nested deeper than this is refused before it is looked at (the page never nests beyond 4).
MAX_DEPTH = 16


def recovery_path(output: str | os.PathLike | None, source: str | os.PathLike | None, root: Path) -> Path:
    """Where a session autosaves its keyframes: ``<out>.recovery.json`` next to the ``-o`` file, else
    ``<keyframes>.recovery.json`` in the working directory (``edit.recovery.json`` for standard input)."""
    if output is not None:
        out = Path(output)
        return out.with_name(out.stem + ".recovery.json")
    stem = "edit" if source is None else Path(source).stem
    return root / f"{stem}.recovery.json"


class Editor:
    """The state behind one editor page: a session, its scene, and where it may write.

    Parameters
    ----------
    scene : Scene
        The keyframes (with their times, uniform when unset) and what the file said besides.
    source : path-like, optional
        The keyframe file: never written.
    output : path-like, optional
        The motion file given with ``-o``: may be written even outside ``root``.
    root : path-like, optional
        Files may be written at or below this folder; default the working directory.
    knots_per_interval : int, default 3
    order : {1, 2}, default 2
        R or R*.
    energy : float, default 0
        Weight of the energy of the scene's test points (default the unit cube's corners).
    recovery : path-like, optional
        Where every change is autosaved (the keyframes, as a keyframe file); None: nowhere.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes
    >>> from affmotion.io import Scene
    >>> keys = Keyframes(linear=[np.eye(2), np.diag([2.0, 1.0]), np.eye(2)], translation=[[0, 0], [1, 0], [2, 0]])
    >>> editor = Editor(Scene(keys), knots_per_interval=1)
    >>> reply = editor.handle({"type": "move", "index": 1, "matrix": [[1.5, 0, 1], [0, 1, 0.5], [0, 0, 1]], "seq": 7})
    >>> reply["type"], reply["seq"], reply["converged"]
    ('state', 7, True)
    >>> editor.handle({"type": "move", "index": 1, "matrix": [[0, 0, 1], [0, 0, 0], [0, 0, 1]]})["message"][:40]
    'Expected `matrix` to have a regular line'
    """

    def __init__(
        self,
        scene: Scene,
        *,
        source: str | os.PathLike | None = None,
        output: str | os.PathLike | None = None,
        root: str | os.PathLike | None = None,
        knots_per_interval: int = 3,
        order: int = 2,
        energy: float = 0.0,
        recovery: str | os.PathLike | None = None,
    ) -> None:
        self.scene = scene
        keys = scene.keyframes.resolved()
        if len(keys) > MAX_KEYFRAMES:
            raise InputError(
                f"The editor takes at most {MAX_KEYFRAMES} keyframes, got {len(keys)}: beyond, starting and every "
                "insert, remove or retime take minutes. Edit a part of them, or thin them out."
            )
        self.source = None if source is None else Path(source).resolve()
        self.output = None if output is None else Path(output).resolve()
        self.root = Path.cwd().resolve() if root is None else Path(root).resolve()
        self.shape = (
            scene.shape if scene.shape is not None else Shape.primitive("letter_k" if keys.dim == 2 else "cube")
        )
        if self.shape.dim != keys.dim:
            raise InputError(f"The scene's shape is {self.shape.dim}D but the keyframes are {keys.dim}D.")
        self.order, self.energy = _check_order(order), _check_energy(energy)
        self.session = EditSession(keys, self._objective(), _check_knots(knots_per_interval))
        self.last_ms = 0.0
        self.recovery = None if recovery is None else Path(recovery).resolve()
        self.written: set[Path] = set()  # files this session wrote: replacing them needs no confirmation
        self.saved_keys = self.session.keyframes  # the keyframes when last saved (or loaded)
        self.stamp = time.strftime("%Y%m%d-%H%M%S")
        self._sent: tuple | None = None  # (knots, keyframe matrices, coefficients) of the last state sent

    # --- the objective -------------------------------------------------------------

    def _objective(self, order: int | None = None, energy: float | None = None) -> Objective:
        order = self.order if order is None else order
        energy = self.energy if energy is None else energy
        objective: Objective = Rigidity(self.scene.test_vectors, self.scene.weights, order=order)
        if energy > 0:
            points = self.scene.test_points if self.scene.test_points is not None else None
            dim = self.scene.keyframes.dim
            term = Energy(unit_cube_corners(dim) if points is None else points, self.scene.masses)
            objective = objective + energy * term
        return objective

    # --- messages --------------------------------------------------------------------

    def handle(self, message: Any) -> dict[str, Any]:
        """The reply to one message (a parsed JSON value); never raises, and leaves the session as it was
        for any message it refuses (the session changes only when an edit has succeeded)."""
        seq = message.get("seq") if isinstance(message, dict) else None
        seq = seq if isinstance(seq, int) and not isinstance(seq, bool) and abs(seq) < 2**53 else None
        try:
            if not isinstance(message, dict):
                raise InputError(f"Expected a JSON object as message, got {_kind(message)}.")
            _check_depth(message)
            kind = check_choice(message.get("type"), "type", _HANDLERS)
            started = time.perf_counter()
            reply = _HANDLERS[kind](self, message)
            self.last_ms = (time.perf_counter() - started) * 1e3
            if reply is None:
                reply = self.state() if kind == "state" else self.update()
        except (AffmotionError, OSError, ImportError) as error:
            reply = {"type": "error", "message": str(error)}
        except Exception as error:  # a page must never lose its connection to a bad message
            print(
                f"affmotion edit: refused a {_kind(message)} message: {type(error).__name__}: {error}", file=sys.stderr
            )
            reply = {
                "type": "error",
                "message": f"Could not do that ({type(error).__name__}: {error}); nothing changed.",
            }
        reply["seq"] = seq
        return reply

    def _move(self, message: dict) -> None:
        keys = self.session.keyframes
        shape = (keys.dim + 1, keys.dim + 1)
        drag, settle = _flag(message, "drag"), len(keys) < WINDOW_FROM
        if "indices" in message:
            indices, matrices = message.get("indices"), message.get("matrices")
            if not isinstance(indices, list) or not isinstance(matrices, list) or len(indices) != len(matrices):
                raise InputError("Expected `indices` and `matrices`: two lists of the same length.")
            if not 0 < len(indices) <= len(keys):
                raise InputError(f"Expected 1 to {len(keys)} `indices`, got {len(indices)}.")
            changes = {}
            for k, (index, matrix) in enumerate(zip(indices, matrices)):
                changes[_index(index, len(keys))] = check_array(matrix, f"matrices[{k}]", shape=shape)
            if len(changes) != len(indices):
                raise InputError("Expected every keyframe at most once in `indices`.")
            self.session.move_several(changes, merge=drag, settle=settle)
            return
        index = _index(message.get("index"), len(keys))
        matrix = check_array(message.get("matrix"), "matrix", shape=shape)
        self.session.move(index, matrix, merge=drag, settle=settle)

    def _retime(self, message: dict) -> None:
        times = self.session.keyframes.times.copy()
        index = _index(message.get("index"), times.size)
        t = check_number(message.get("t"), "t")
        lo = times[index - 1] if index > 0 else -math.inf
        hi = times[index + 1] if index + 1 < times.size else math.inf
        if not lo < t < hi:
            raise InputError(
                f"Expected `t` strictly between the neighbouring keyframes' times ({lo:g}, {hi:g}), got {t:g}."
            )
        times[index] = t
        self.session.retime(times, merge=_flag(message, "drag"))

    # --- the whole problem, after window moves ------------------------------------------

    def settle(self, cancel: Callable[[], bool] | None = None) -> bool:
        """Finish the whole problem after window moves (see :meth:`affmotion.EditSession.settle`); thread-safe."""
        return self.session.settle(cancel)

    @property
    def unsaved(self) -> bool:
        """bool: whether the keyframes differ from those last saved (or loaded)."""
        keys = self.session.keyframes
        return keys is not self.saved_keys and keys != self.saved_keys

    def autosave(self) -> Path | None:
        """Write the keyframes to the recovery file (when there is one and they changed); returns it."""
        if self.recovery is None or not self.unsaved:
            return None
        return write_atomic(self.recovery, keyframes_to_json(self._scene()), inputs=self._inputs())

    def discard_recovery(self) -> None:
        """Delete the recovery file: everything is saved (a clean end of the session)."""
        if self.recovery is not None and not self.unsaved:
            self.recovery.unlink(missing_ok=True)

    def _insert(self, message: dict) -> None:
        keys = self.session.keyframes
        if len(keys) >= MAX_KEYFRAMES:
            raise InputError(f"The editor takes at most {MAX_KEYFRAMES} keyframes.")
        t = check_number(message.get("t"), "t")
        lo, hi = self.session.motion.domain
        matrix = message.get("matrix")
        if matrix is None:
            if not lo < t < hi:
                raise InputError(f"Expected `t` strictly inside ({lo:g}, {hi:g}), got {t:g}.")
            matrix = self.session.motion(t)
        self.session.insert(t, matrix)

    def _remove(self, message: dict) -> None:
        self.session.remove(_index(message.get("index"), len(self.session.keyframes)))

    def _configure(self, message: dict) -> None:
        order = _check_order(message.get("order", self.order))
        energy = _check_energy(message.get("energy", self.energy))
        knots = _check_knots(message.get("knots_per_interval", self.session.knots_per_interval))
        self.session.reconfigure(objective=self._objective(order, energy), knots_per_interval=knots)
        self.order, self.energy = order, energy

    def _undo(self, message: dict) -> None:
        self.session.undo()
        self._sync_objective()

    def _redo(self, message: dict) -> None:
        self.session.redo()
        self._sync_objective()

    def _sync_objective(self) -> None:
        # Undo and redo may cross a reconfiguration: read the order and weight back from the objective.
        objective = self.session.objective
        terms = getattr(objective, "terms", ((1.0, objective),))
        for _, term in terms:
            if isinstance(term, Rigidity):
                self.order = term.order
        self.energy = sum(weight for weight, term in terms if isinstance(term, Energy))

    def _state(self, message: dict) -> None:
        return None

    def _scene(self) -> Scene:
        scene = self.scene
        return Scene(
            self.session.keyframes, scene.test_vectors, scene.weights, scene.test_points, scene.masses, scene.shape
        )

    def _save(self, message: dict) -> dict[str, Any]:
        what = check_choice(message.get("what"), "what", ("keyframes", "motion"))
        path = self.writable(message.get("path"), (".json",))
        if (ask := self._confirm(path, message)) is not None:
            return ask
        keys = self.session.keyframes
        if what == "motion":
            self.session.settle()  # the whole problem's optimum, not a window's
            written = write_atomic(path, self.motion_json(), inputs=self._inputs())
        else:
            written = write_atomic(path, keyframes_to_json(self._scene()), inputs=self._inputs())
        self.written.add(Path(written).resolve())
        self.saved_keys = keys
        return {"type": "saved", "what": what, "path": str(written), "unsaved": self.unsaved}

    def _export(self, message: dict) -> dict[str, Any]:
        from ..export import export_file

        path = self.writable(message.get("path"), None)
        if (ask := self._confirm(path, message)) is not None:
            return ask
        self.session.settle()
        written = export_file(
            self.session.motion,
            self.shape,
            path,
            keyframe_times=self.session.keyframes.times,
            inputs=self._inputs(),
        )
        self.written.add(Path(written).resolve())
        return {"type": "saved", "what": "export", "path": str(written), "unsaved": self.unsaved}

    def _confirm(self, path: Path, message: dict) -> dict[str, Any] | None:
        """A ``confirm`` reply when ``path`` exists, was not written by this session and may not be replaced."""
        if not path.exists() or path in self.written or _flag(message, "overwrite"):
            return None
        return {
            "type": "confirm",
            "message": f"{self._shown(path)} exists (not written by this session): replace it?",
            "request": {k: v for k, v in message.items() if k != "seq"} | {"overwrite": True},
        }

    # --- paths -----------------------------------------------------------------------

    def _inputs(self) -> list[Path]:
        return [] if self.source is None else [self.source]

    def writable(self, path: object, suffixes: tuple[str, ...] | None) -> Path:
        """The path, resolved, if the editor may write it: the ``-o`` file, or at or below ``root``; never the input.

        Raises
        ------
        InputError
            Naming why not.
        """
        if not isinstance(path, str) or not path.strip() or "\x00" in path or len(path) > 4096:
            raise InputError("Expected `path` to be a file name.")
        given = Path(path)
        target = (given if given.is_absolute() else self.root / given).resolve()
        if target != self.output and not target.is_relative_to(self.root):
            raise InputError(
                f"Refusing to write {path}: the editor writes only the -o file"
                + (f" ({self.output})" if self.output else "")
                + f" and files below the working directory {self.root}."
            )
        if target.is_dir():
            raise InputError(f"Refusing to write {path}: it is a folder.")
        if suffixes is not None and target.suffix.lower() not in suffixes:
            raise InputError(f"Expected a file name ending in {' or '.join(suffixes)}, got {path}.")
        check_not_input(target, self._inputs())
        return target

    def default_paths(self) -> dict[str, str]:
        """Where saving goes unless the page says otherwise (relative to ``root`` where below it).

        The export's name carries the session's start time, so that two sessions do not export onto
        one file (and an existing file is replaced only after a confirmation on the page).
        """
        stem = "keyframes" if self.source is None else self.source.stem
        motion = self.output if self.output is not None else self.root / "motion.json"
        export = motion.with_name(f"{motion.stem}-{self.stamp}.glb")
        return {
            "keyframes": self._shown(self.root / f"{stem}-edited.json"),
            "motion": self._shown(motion),
            "export": self._shown(export if export.is_relative_to(self.root) else self.root / export.name),
        }

    def _shown(self, path: Path) -> str:
        return str(path.relative_to(self.root)) if path.is_relative_to(self.root) else str(path)

    # --- what the page is sent -------------------------------------------------------

    def motion_json(self) -> str:
        """The current motion as the text of a motion file (:func:`affmotion.io.motion_to_json`)."""
        session = self.session
        info = {
            "objective": repr(session.objective),
            "options": {"knots_per_interval": session.knots_per_interval, "degree": session.degree},
            "value": session.value,
            "lower_bound": session.lower_bound,
            "ratio": _finite(session.ratio),
            "converged": session.converged,
            "made_by": "affmotion edit",
        }
        return motion_to_json(session.motion, info, keyframe_times=session.keyframes.times)

    def setup(self) -> dict[str, Any]:
        """The first message to a page: the dimension, the shape, the limits, the default paths."""
        shape = self.shape
        d = shape.dim
        if d == 2:
            drawn = {"polylines": [line.tolist() for line in shape.polylines or ()]}
            if not drawn["polylines"]:
                vertices, triangles = shape.mesh()
                drawn = {"vertices": vertices[:, :2].tolist(), "triangles": triangles.tolist()}
        else:
            vertices, triangles = shape.mesh()
            drawn = {"vertices": vertices.tolist(), "triangles": triangles.tolist()}
        return {
            "type": "setup",
            "dim": d,
            "shape": drawn,
            "trajectory_points": shape.trajectory_points(8).tolist(),
            "paths": self.default_paths(),
            "max_knots_per_interval": MAX_KNOTS_PER_INTERVAL,
            "recovery": None if self.recovery is None else str(self.recovery),
            "source": None if self.source is None else self.source.name,
        }

    def state(self, baseline: bool = True) -> dict[str, Any]:
        """The whole state: keyframes, the motion's B-spline, the certificate, the settings (``full: true``).

        With ``baseline`` (for the pages) it is what the next :meth:`update` tells the changes from.
        """
        session = self.session
        keys, motion = session.keyframes, session.motion
        if baseline:
            self._sent = (motion.knots, keys.matrices, motion.coefficients)
        q, _ = _test_vectors(session.objective, keys.dim)
        return self._scalars() | {
            "full": True,
            "times": keys.times.tolist(),
            "keyframes": keys.matrices.tolist(),
            "knots": motion.knots.tolist(),
            "degree": motion.degree,
            "coefficients": motion.coefficients.tolist(),
            "test_vectors": q.tolist(),
        }

    def update(self) -> dict[str, Any]:
        """What changed since the last state sent (``full: false``), or the whole state when the knots did."""
        session = self.session
        keys, motion = session.keyframes, session.motion
        if self._sent is None or not np.array_equal(self._sent[0], motion.knots) or len(keys) != len(self._sent[1]):
            return self.state()
        _, old_keys, old_coefficients = self._sent
        matrices, coefficients = keys.matrices, motion.coefficients
        changed = np.flatnonzero(np.any(matrices != old_keys, axis=(1, 2)))
        rows = np.flatnonzero(np.any(coefficients != old_coefficients, axis=(1, 2)))
        first, last = (int(rows[0]), int(rows[-1]) + 1) if rows.size else (0, 0)
        self._sent = (motion.knots, matrices, coefficients)
        return self._scalars() | {
            "full": False,
            "changed": {str(int(i)): matrices[i].tolist() for i in changed},
            "patch": {"first": first, "coefficients": coefficients[first:last].tolist()},
        }

    def _scalars(self) -> dict[str, Any]:
        session = self.session
        settled = session.settled
        return {
            "type": "state",
            "count": len(session.keyframes),
            "value": _finite(session.value),
            "lower_bound": _finite(session.lower_bound) if settled else None,
            "ratio": _finite(session.ratio) if settled else None,
            "converged": session.converged,
            "settled": settled,
            "iterations": session.iterations,
            "message": session.message,
            "ms": self.last_ms,
            "order": self.order,
            "energy": self.energy,
            "knots_per_interval": session.knots_per_interval,
            "can_undo": session.can_undo,
            "can_redo": session.can_redo,
            "unsaved": self.unsaved,
        }


_HANDLERS = {
    "move": Editor._move,
    "retime": Editor._retime,
    "insert": Editor._insert,
    "remove": Editor._remove,
    "configure": Editor._configure,
    "undo": Editor._undo,
    "redo": Editor._redo,
    "save": Editor._save,
    "export": Editor._export,
    "state": Editor._state,
}


def _kind(value: object) -> str:
    """How a JSON value is called in a message."""
    names = {dict: "object", list: "array", str: "string", bool: "boolean", int: "number", float: "number"}
    return "null" if value is None else names.get(type(value), type(value).__name__)


def _check_depth(message: object) -> None:
    """Refuse a message nested deeper than :data:`MAX_DEPTH` (without recursing into it)."""
    level, depth = [message], 0
    while level:
        depth += 1
        if depth > MAX_DEPTH:
            raise InputError(f"Expected a message nested at most {MAX_DEPTH} deep.")
        level = [
            v
            for item in level
            for v in (item.values() if isinstance(item, dict) else item)
            if isinstance(v, dict | list)
        ]


def _flag(message: dict, name: str) -> bool:
    value = message.get(name, False)
    if not isinstance(value, bool):
        raise InputError(f"Expected `{name}` to be true or false, got {value!r}.")
    return value


def _index(value: object, count: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < count:
        raise InputError(f"Expected `index` to be an integer in [0, {count}), got {value!r}.")
    return value


def _check_order(value: object) -> int:
    if value not in (1, 2) or isinstance(value, bool):
        raise InputError(f"Expected `order` 1 (R) or 2 (R*), got {value!r}.")
    return int(value)


def _check_energy(value: object) -> float:
    return check_number(value, "energy", sign="non-negative")


def _check_knots(value: object) -> int:
    knots = check_positive_int(value, "knots_per_interval")
    if knots > MAX_KNOTS_PER_INTERVAL:
        raise InputError(f"Expected `knots_per_interval` <= {MAX_KNOTS_PER_INTERVAL}, got {knots}.")
    return knots


def _test_vectors(objective: Objective, dim: int) -> tuple[np.ndarray, np.ndarray]:
    terms = getattr(objective, "terms", ((1.0, objective),))
    for _, term in terms:
        if isinstance(term, Rigidity):
            return term.resolved(dim)
    return np.eye(dim), np.ones((dim, dim))


def _finite(value: float) -> float | None:
    """JSON has no inf or NaN: None stands for them."""
    return float(value) if math.isfinite(value) else None
