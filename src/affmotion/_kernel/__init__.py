"""The private low floor: B-spline, affine-row, banded and quadrature kernels, and their compiled copies.

No API promise (like bezier's ``hazmat``): everything above may import from here,
including names with a leading underscore, and these modules import nothing of
affmotion but the foundation (errors, validation). :mod:`.compiled` is the one
place that picks numba or NumPy for a problem's size.
"""
