"""Rigid projection of an affine motion (``docs/math.md`` §10).

With the polar decomposition ``A(t) = U(t) P(t)`` (U orthogonal, P symmetric
positive definite), ``x ↦ v(t) + U(t) x`` is a rigid motion that agrees with the
affine one wherever A(t) is a rotation — at every rigid keyframe in particular.
From the SVD ``A = W Σ Vᵀ``: ``U = W Vᵀ`` and ``P = V Σ Vᵀ``.

Derivatives
-----------
Write ``Ω = Uᵀ U'`` (skew). Differentiating ``A = U P`` gives
``Uᵀ A' = Ω P + P'``; as P' is symmetric, the skew part is the Sylvester equation

    Ω P + P Ω = Uᵀ A' − A'ᵀ U,

which the eigenbasis of P diagonalises: ``(Vᵀ Ω V)_ij = (Vᵀ C V)_ij / (σ_i + σ_j)``.
Then ``P' = Uᵀ A' − Ω P``, ``U' = U Ω``. Once more,
``Uᵀ A'' − Ω² P − 2 Ω P' = Ω' P + P''`` gives Ω' from the same equation, and
``U'' = U (Ω² + Ω')``. All batched over the parameters.

References
----------
.. [1] K. Shoemake, T. Duff, "Matrix animation and polar decomposition", Proceedings of
   Graphics Interface '92 (1992), 258–264.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from .._kernel.affine import gram
from .._validation import check_array, check_choice, check_motion
from ..errors import InputError
from .keyframes import Keyframes
from .motion import AffineSplineMotion, Motion, MotionBase

__all__ = ["KEYFRAME_TOLERANCE", "RigidMotion", "check_rigid_keyframes", "deviation_from_rigid", "rigidify"]


def _sylvester(c: np.ndarray, v: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """X with X P + P X = C for P = V diag(σ) Vᵀ, all stacked (N, d, d)."""
    vt = np.swapaxes(v, -1, -2)
    return v @ ((vt @ c @ v) / (sigma[:, :, None] + sigma[:, None, :])) @ vt


class RigidMotion(MotionBase):
    """The rigid motion ``x ↦ v(t) + U(t) x``, U(t) the orthogonal polar factor of A(t).

    Made by :func:`rigidify`. Immutable; has the motion protocol
    (:class:`~affmotion.Motion`, with ``nu`` = 0, 1, 2) and :meth:`rotation`.

    Attributes
    ----------
    base : object with the motion protocol
        The affine motion projected.
    domain : (float, float)
    dim : int
    """

    __slots__ = ("_base",)

    def __init__(self, base: Motion) -> None:
        self._set(_base=check_motion(base, "base"))

    @property
    def base(self) -> object:
        """The affine motion this is the rigid projection of."""
        return self._base

    @property
    def domain(self) -> tuple[float, float]:
        """(float, float): the base motion's parameter interval."""
        lo, hi = self._base.domain
        return float(lo), float(hi)

    @property
    def dim(self) -> int:
        """int: the dimension d of the space."""
        return int(self._base.dim)

    @property
    def breakpoints(self) -> np.ndarray:
        """ndarray: the base motion's breakpoints (or just the domain's ends)."""
        points = getattr(self._base, "breakpoints", None)
        return np.asarray(self.domain if points is None else points, dtype=float)

    def _factors(self, t: ArrayLike, nu: int) -> list[np.ndarray]:
        """[U, U', …, U^(nu)], each (..., d, d)."""
        x = check_array(t, "t")
        d = self.dim
        a = np.asarray(self._base.linear(x)).reshape(-1, d, d)
        w, sigma, vt = np.linalg.svd(a)
        det = np.linalg.det(a)
        bad = np.flatnonzero(~(det > 0) | ~(sigma[:, -1] > 0))
        if bad.size:
            i = int(bad[0])
            raise InputError(
                f"Cannot rigidify at t = {x.ravel()[i]:g}: det A(t) = {det[i]:.6g} <= 0, so the polar factor "
                "of A(t) is not a rotation."
            )
        u = w @ vt
        out = [u]
        if nu >= 1:
            v = np.swapaxes(vt, -1, -2)
            p = (v * sigma[:, None, :]) @ vt
            ut = np.swapaxes(u, -1, -2)
            b1 = ut @ np.asarray(self._base.linear(x, 1)).reshape(-1, d, d)
            omega = _sylvester(b1 - np.swapaxes(b1, -1, -2), v, sigma)
            out.append(u @ omega)
            if nu >= 2:
                p1 = b1 - omega @ p
                p1 = 0.5 * (p1 + np.swapaxes(p1, -1, -2))
                omega2 = omega @ omega
                b2 = ut @ np.asarray(self._base.linear(x, 2)).reshape(-1, d, d) - omega2 @ p - 2.0 * omega @ p1
                omega_dot = _sylvester(b2 - np.swapaxes(b2, -1, -2), v, sigma)
                out.append(u @ (omega2 + omega_dot))
        return [m.reshape(x.shape + (d, d)) for m in out]

    def linear(self, t: ArrayLike, nu: int = 0) -> np.ndarray:
        """The rotation U(t) (or its nu-th derivative).

        Parameters
        ----------
        t : array-like, shape (...)
            Parameters inside the domain.
        nu : {0, 1, 2}, default 0

        Returns
        -------
        linear : ndarray, shape (..., d, d)

        Raises
        ------
        InputError
            Where det A(t) <= 0: its polar factor is no rotation (a
            reflection, or undefined).
        """
        nu = check_choice(nu, "nu", (0, 1, 2), expected="0, 1 or 2")
        return self._factors(t, nu)[-1]

    def translation(self, t: ArrayLike, nu: int = 0) -> np.ndarray:
        """The translation v(t) of the base motion (or its nu-th derivative), shape (..., d)."""
        return np.asarray(self._base.translation(t, nu))

    def rotation(self, t: ArrayLike) -> Rotation | np.ndarray:
        """The rotation at t as SciPy's Rotation (3D) or as an angle (2D).

        Parameters
        ----------
        t : float or array-like, shape (N,)

        Returns
        -------
        scipy.spatial.transform.Rotation, or ndarray of shape t.shape
            In 3D a Rotation (a single one for scalar t); in 2D the angles in
            radians, in (−π, π] (``np.unwrap`` them for a continuous curve).

        Raises
        ------
        InputError
            In dimensions other than 2 and 3, or (3D) for t with more than one axis.
        """
        d = self.dim
        if d == 2:
            u = self.linear(t)
            return np.arctan2(u[..., 1, 0], u[..., 0, 0])
        if d == 3:
            x = check_array(t, "t")
            if x.ndim > 1:
                raise InputError(f"Expected `t` to be a number or 1-D for Rotation, got shape {x.shape}.")
            return Rotation.from_matrix(self.linear(x))
        raise InputError(f"`rotation` is defined in 2D (angle) and 3D (Rotation), not in R^{d}.")

    def __repr__(self) -> str:
        lo, hi = self.domain
        return f"<RigidMotion (dim={self.dim}, domain=[{lo:g}, {hi:g}]) of {type(self._base).__name__}>"


def rigidify(motion: Motion) -> RigidMotion:
    """The rigid projection ``x ↦ v(t) + U(t) x`` of an affine motion.

    U(t) is the orthogonal polar factor of A(t) (``A = U P``, P symmetric
    positive definite), the rotation nearest to A(t) in the Frobenius norm.
    Where A(t) is a rotation — at rigid keyframes, say — U(t) = A(t), so the
    rigid motion meets those keyframes; the translation is the base motion's.
    As smooth as A(t) (the polar factor is an analytic function of an
    invertible matrix); derivatives up to the second are exact.

    Parameters
    ----------
    motion : object with the motion protocol
        E.g. an :class:`~affmotion.AffineSplineMotion`, a baseline, or the
        result of :func:`~affmotion.minimize_distortion`.

    Returns
    -------
    RigidMotion
        Evaluating it where det A(t) <= 0 raises InputError: there the polar
        factor is a reflection (or undefined), not a rotation.

    Raises
    ------
    InputError
        For an object without the motion protocol.

    See Also
    --------
    affmotion.analysis.baselines.polar

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes, interpolate, rigidify
    >>> angles = [0.0, 0.8, 1.6]
    >>> rot = [[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles]
    >>> affine = interpolate(Keyframes(linear=rot, translation=[[0, 0], [1, 0], [2, 1]]))
    >>> rigid = rigidify(affine)
    >>> u = rigid.linear(np.linspace(0, 2, 5))
    >>> bool(np.allclose(u @ np.swapaxes(u, 1, 2), np.eye(2), atol=1e-12))
    True
    >>> rigid.rotation([0.0, 1.0, 2.0]).round(12)   # the keyframe angles
    array([0. , 0.8, 1.6])
    """
    return RigidMotion(motion)


KEYFRAME_TOLERANCE = 1e-6
"""Keyframes whose linear parts deviate more from a rotation (max |AᵀA − I|) are refused by the rigid mode."""


_SAMPLES_PER_SPAN = 16


def check_rigid_keyframes(keyframes: Keyframes, what: str = "The rigid mode") -> None:
    """Raise InputError unless every keyframe's linear part is a rotation (to :data:`KEYFRAME_TOLERANCE`).

    Parameters
    ----------
    keyframes : Keyframes
    what : str, default "The rigid mode"
        Who needs them, for the message.

    Raises
    ------
    InputError
        Naming the first keyframe that is not rigid, its deviation and determinant.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import Keyframes
    >>> from affmotion.model.rigid_projection import check_rigid_keyframes
    >>> check_rigid_keyframes(Keyframes(linear=[np.eye(2), [[0, -1], [1, 0]]]))
    >>> check_rigid_keyframes(Keyframes(linear=[np.eye(2), [[0, -2], [1, 0]]]))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    affmotion.errors.InputError: The rigid mode needs rigid keyframes, but keyframe 1 has max |AᵀA − I| = 3 (det 2); ...
    """
    a = keyframes.linear
    d = keyframes.dim
    deviation = np.abs(gram(a) - np.eye(d)).max(axis=(1, 2))
    det = np.linalg.det(a)
    bad = np.flatnonzero(~(deviation <= KEYFRAME_TOLERANCE) | ~(det > 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(
            f"{what} needs rigid keyframes, but keyframe {i} has max |AᵀA − I| = {deviation[i]:.3g} "
            f"(det {det[i]:.3g}); rotations (det > 0) to {KEYFRAME_TOLERANCE:g} are expected. Orthonormalise "
            "them (scipy.spatial.transform.Rotation.from_matrix) or optimise without rigid mode."
        )


def deviation_from_rigid(motion: AffineSplineMotion, samples_per_span: int = _SAMPLES_PER_SPAN) -> float:
    """max ‖A(t)ᵀA(t) − I‖₂ over ``samples_per_span`` equally spaced parameters of every knot span (ends included).

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion import AffineSplineMotion
    >>> from affmotion.model.rigid_projection import deviation_from_rigid
    >>> grow = AffineSplineMotion.bezier([np.eye(3), np.diag([2.0, 2.0, 1.0])])   # 2D, A(t) = (1 + t) I
    >>> deviation_from_rigid(grow)   # at t = 1: |2² − 1|
    3.0
    """
    breaks = motion.breakpoints
    u = np.linspace(0.0, 1.0, samples_per_span)
    t = (breaks[:-1, None] + np.diff(breaks)[:, None] * u).ravel()
    a = motion.linear(t)
    # ‖AᵀA − I‖₂ = max |λ(AᵀA) − 1|: the eigenvalues of a symmetric matrix, cheaper than an SVD
    return float(np.max(np.abs(np.linalg.eigvalsh(gram(a)) - 1.0)))
