"""The solve floor: interpolation, the elimination of the keyframe conditions, the reduced problem, Newton.

:mod:`.interpolation` (the C2 start), :mod:`.constraints` and :mod:`.problem`
(the unconstrained problem in the free unknowns), :mod:`.newton` (the one Newton
core: exact quartic line search, damping, stopping rule), :mod:`.optimization`
(one Newton run on a fixed spline space), :mod:`.stages` and
:mod:`.pipeline` (refinement and degree elevation, paper Section 4), the rigid
mode (:mod:`.rigid_mode`) and the editor's incremental re-optimisation
(:mod:`.edit_session`).
"""
