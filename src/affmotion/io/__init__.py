"""Files: keyframes in, motions and sampled frames out.

Keyframe files
--------------
JSON (``.json``), documented in the README::

    {
      "format": "affmotion-keyframes", "version": 1, "dimension": 2,
      "keyframes": [
        {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "time": 0.0},
        {"linear": [[0, -1], [1, 0]], "translation": [3, 1], "time": 1.0}
      ],
      "test_vectors": [[1, 0], [0, 1]],          (optional, for the rigidity)
      "weights": [[1, 1], [1, 1]],               (optional)
      "test_points": [[1, 0], [0, 1]],           (optional, for the energy)
      "masses": [1, 1],                          (optional)
      "shape": {"primitive": "letter_k"}         (optional, drawn in plots)
    }

Times are given for every keyframe or for none. NumPy files hold homogeneous
matrices: ``.npy`` an array (M, d+1, d+1); ``.npz`` the arrays ``matrices``
(M, d+1, d+1) and optionally ``times`` (M,). CSV files (``.csv``, such as
``affmotion sample`` writes) have a header row and one row per keyframe:
optionally ``t`` (or ``time``) and ``frame`` (ignored), and the matrix entries
``m00, m01, …`` — all (d+1)² of them, or the first d rows. NumPy and CSV files
cannot hold test vectors, weights, test points, masses or a shape (and
``.npy`` no times): :func:`save_keyframes` refuses to drop them unless told to.
:func:`read_scene` reads the same formats from bytes (standard input),
telling them apart by their first bytes.

Motion files
------------
JSON with ``"format": "affmotion-motion"``, ``version`` (2), ``dimension``,
``degree``, ``knots``, ``coefficients`` (n × d × (d+1)), ``keyframe_times``
(the parameters of the keyframes the motion passes through) and ``info`` (how
the motion was made: objective, options, value, lower bound, stages). A motion
whose times lie far from 0 (``AffineSplineMotion.origin``) has ``origin`` and
its ``knots`` counted from it.
Floats are written with ``repr`` precision, so a motion round-trips exactly.
Version 1 files, which kept the keyframe times in ``info``, still load; the
loaders give the times as ``info["keyframe_times"]`` either way.

Reading
-------
The readers are strict. Numbers are real numbers: strings, booleans, null and
integers beyond a float's range are refused, as are ``.npy``/``.npz`` arrays of
such types. A keyframe gives ``matrix`` or ``linear`` (with ``translation``),
never both. A field the format does not define is refused, naming the known
field closest to it; ``allow_unknown_fields=True`` ignores such fields instead
(``--allow-unknown-fields`` on the command line). Every error is a
:class:`~affmotion.errors.FileFormatError` naming the file and the field down
to the entry, e.g. ``keys.json: keyframes[2].matrix[1][0]: expected a real
number, got '1' (a string).``

Every writer goes through :func:`write_atomic_with`: a temporary file in the
same folder, then a rename, and never onto a file the user named as input.
The temporary's name carries the writing process's id
(``.out.json.affmotion-4242-k3j2h1ab.tmp.json``), so that a later write into
the folder recognises and removes those of processes that died (killed
mid-write) while it leaves those of running ones alone.

Modules
-------
- :mod:`~affmotion.io.atomic` — atomic writes, never onto an input; temporaries of dead writers removed;
- :mod:`~affmotion.io.formats` — the formats' names and versions, strict JSON (read and written:
  :func:`json_text`, never NaN or Infinity), the header check, numbers;
- :mod:`~affmotion.io.keyframe_files` — :class:`Scene`, keyframe files in JSON, NPY/NPZ and CSV;
- :mod:`~affmotion.io.motion_files` — motion files;
- :mod:`~affmotion.io.frames` — :func:`frame_times` and the text of sampled frames;
- :mod:`~affmotion.io.mocap` — motion-capture markers (C3D, CSV); :mod:`~affmotion.io.bvh` — joint poses (BVH).
- :mod:`~affmotion.io.filled` — a marker recording written back with its gaps filled from fits;
- :mod:`~affmotion.io.gltf_animation` (pygltflib), :mod:`~affmotion.io.usd_animation` (usd-core) —
  keyframes from a glTF node's or a USD prim's animation (``affmotion convert``);
- :mod:`~affmotion.io.axes` — the axes, length units and time scale the exports and those readers share.
"""

from __future__ import annotations

# The errors of the readers and writers, importable from here as before the split (tests/test_io.py does).
from ..errors import FileFormatError as FileFormatError
from ..errors import InputError as InputError
from .atomic import check_not_input, remove_stale_temporaries, write_atomic, write_atomic_with
from .formats import KEYFRAME_FORMAT, MOTION_FORMAT, MOTION_VERSION, NONFINITE_SUFFIX, VERSION, json_data, json_text
from .frames import frame_times, matrix_column, sample_text, samples_to_text
from .keyframe_files import (
    Scene,
    dropped_by,
    keyframes_to_json,
    load_keyframes,
    load_scene,
    read_scene,
    save_keyframes,
)
from .motion_files import (
    load_motion,
    load_motion_info,
    load_motion_with_info,
    motion_to_json,
    read_motion_with_info,
    save_motion,
)

__all__ = [
    "KEYFRAME_FORMAT",
    "MOTION_FORMAT",
    "MOTION_VERSION",
    "NONFINITE_SUFFIX",
    "VERSION",
    "Scene",
    "check_not_input",
    "dropped_by",
    "frame_times",
    "json_data",
    "json_text",
    "keyframes_to_json",
    "load_keyframes",
    "load_motion",
    "load_motion_info",
    "load_motion_with_info",
    "load_scene",
    "matrix_column",
    "motion_to_json",
    "read_motion_with_info",
    "read_scene",
    "remove_stale_temporaries",
    "sample_text",
    "samples_to_text",
    "save_keyframes",
    "save_motion",
    "write_atomic",
    "write_atomic_with",
]
