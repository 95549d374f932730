"""The objectives floor: R, R*, E and the smoothness S of a motion, their certificates and their assembly.

Each objective is exact (Gauss quadrature of a polynomial integrand) with its
gradient, block-banded Hessian and the quartic along a step; :mod:`.assembly`
is the layout they share, :mod:`.certificate` the lower bounds (Holladay), and
:mod:`.normalization` the units a problem is solved in.
"""

from .base import LinearCombination, Objective

__all__ = ["LinearCombination", "Objective"]
