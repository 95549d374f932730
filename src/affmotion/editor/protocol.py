"""What the browser editor's messages do: a synchronous protocol over an :class:`~affmotion.EditSession`.

The web server (:mod:`affmotion.editor.server`) only moves JSON between the
page and :class:`Editor`; everything that decides — validation, the session,
which paths may be written — is here, testable without a network or browser.

Messages from the page (JSON objects, ``type`` says which):

========================  ===========================================================
``move``                  ``index``, ``matrix`` (d+1 × d+1); ``drag``: continues a drag
``insert``                ``t``; ``matrix`` optional (default: the motion's pose at t)
``remove``                ``index``
``configure``             ``order`` (1: R, 2: R*), ``energy`` (weight >= 0), ``knots_per_interval``
``undo``, ``redo``
``save``                  ``what`` ("keyframes" or "motion"), ``path``
``export``                ``path`` (a suffix of :func:`affmotion.export.export_file`)
``state``                 ask for the state again
========================  ===========================================================

Each gets one reply: ``state`` (keyframes, sampled motion, value, bound, ratio,
inner products, …), ``saved`` (``path``), or ``error`` (``message``; the
session is unchanged). Every reply echoes the message's ``seq``.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from .._kernel.affine import inner_products
from .._validation import check_array, check_choice, check_number, check_positive_int
from ..errors import AffmotionError, InputError
from ..io import Scene, check_not_input, keyframes_to_json, motion_to_json, write_atomic
from ..model.shapes import Shape
from ..objectives.base import Objective
from ..objectives.energy import Energy, unit_cube_corners
from ..objectives.rigidity import Rigidity
from ..solve.edit_session import EditSession

__all__ = ["MAX_KNOTS_PER_INTERVAL", "SAMPLES", "Editor"]

SAMPLES = 241  # motion samples sent to the page per state
MAX_KNOTS_PER_INTERVAL = 8
MAX_KEYFRAMES = 200
GHOSTS = 9  # instants at which the page draws the object along the motion (besides the keyframes)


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
    ) -> None:
        self.scene = scene
        keys = scene.keyframes.resolved()
        if len(keys) > MAX_KEYFRAMES:
            raise InputError(f"The editor takes at most {MAX_KEYFRAMES} keyframes, got {len(keys)}.")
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
        """The reply to one message (a parsed JSON value); never raises for bad input."""
        seq = message.get("seq") if isinstance(message, dict) else None
        seq = seq if isinstance(seq, int) and not isinstance(seq, bool) else None
        try:
            if not isinstance(message, dict):
                raise InputError("Expected a JSON object as message.")
            kind = check_choice(message.get("type"), "type", _HANDLERS)
            started = time.perf_counter()
            reply = _HANDLERS[kind](self, message)
            self.last_ms = (time.perf_counter() - started) * 1e3
            if reply is None:
                reply = self.state()
        except (AffmotionError, OSError, ImportError) as error:
            reply = {"type": "error", "message": str(error)}
        reply["seq"] = seq
        return reply

    def _move(self, message: dict) -> None:
        keys = self.session.keyframes
        index = _index(message.get("index"), len(keys))
        matrix = check_array(message.get("matrix"), "matrix", shape=(keys.dim + 1, keys.dim + 1))
        self.session.move(index, matrix, merge=bool(message.get("drag", False)))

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

    def _save(self, message: dict) -> dict[str, Any]:
        what = check_choice(message.get("what"), "what", ("keyframes", "motion"))
        path = self.writable(message.get("path"), (".json",))
        if what == "motion":
            written = write_atomic(path, self.motion_json(), inputs=self._inputs())
        else:
            scene = Scene(
                self.session.keyframes,
                self.scene.test_vectors,
                self.scene.weights,
                self.scene.test_points,
                self.scene.masses,
                self.scene.shape,
            )
            written = write_atomic(path, keyframes_to_json(scene), inputs=self._inputs())
        return {"type": "saved", "what": what, "path": str(written)}

    def _export(self, message: dict) -> dict[str, Any]:
        from ..export import export_file

        path = self.writable(message.get("path"), None)
        written = export_file(
            self.session.motion,
            self.shape,
            path,
            keyframe_times=self.session.keyframes.times,
            inputs=self._inputs(),
        )
        return {"type": "saved", "what": "export", "path": str(written)}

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
        """Where saving goes unless the page says otherwise (relative to ``root`` where below it)."""
        stem = "keyframes" if self.source is None else self.source.stem
        motion = self.output if self.output is not None else self.root / "motion.json"
        return {
            "keyframes": self._shown(self.root / f"{stem}-edited.json"),
            "motion": self._shown(motion),
            "export": self._shown(self.root / "motion.glb"),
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
            "source": None if self.source is None else self.source.name,
        }

    def state(self) -> dict[str, Any]:
        """The state message: keyframes, the sampled motion, the certificate, the inner products."""
        session = self.session
        keys, motion = session.keyframes, session.motion
        lo, hi = motion.domain
        t = np.linspace(lo, hi, SAMPLES)
        frames = motion(t)
        q, _ = _test_vectors(session.objective, keys.dim)
        linear = frames[:, : keys.dim, : keys.dim]
        gram = inner_products(linear, q)
        key_gram = inner_products(keys.linear, q)
        upper_i, upper_j = np.triu_indices(q.shape[0])
        ghosts = np.linspace(lo, hi, GHOSTS)
        return {
            "type": "state",
            "times": keys.times.tolist(),
            "keyframes": keys.matrices.tolist(),
            "samples": t.tolist(),
            "frames": frames.tolist(),
            "ghosts": motion(ghosts).tolist(),
            "inner": {
                "pairs": [[int(i), int(j)] for i, j in zip(upper_i, upper_j)],
                "values": gram[:, upper_i, upper_j].T.tolist(),
                "keyframes": key_gram[:, upper_i, upper_j].T.tolist(),
            },
            "value": _finite(session.value),
            "lower_bound": _finite(session.lower_bound),
            "ratio": _finite(session.ratio),
            "converged": session.converged,
            "iterations": session.iterations,
            "message": session.message,
            "ms": self.last_ms,
            "order": self.order,
            "energy": self.energy,
            "knots_per_interval": session.knots_per_interval,
            "degree": session.degree,
            "can_undo": session.can_undo,
            "can_redo": session.can_redo,
        }


_HANDLERS = {
    "move": Editor._move,
    "insert": Editor._insert,
    "remove": Editor._remove,
    "configure": Editor._configure,
    "undo": Editor._undo,
    "redo": Editor._redo,
    "save": Editor._save,
    "export": Editor._export,
    "state": Editor._state,
}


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
