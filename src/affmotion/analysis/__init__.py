"""The analysis floor: measures of a motion, the baselines it is compared with, comparisons and reports.

:mod:`.measures` (distortion, path and rigidity measures of any motion),
:mod:`.baselines` (the other known ways to interpolate affine keyframes),
:mod:`.comparison` (one table of them all) and :mod:`.reports` (what a result
prints and records).
"""
