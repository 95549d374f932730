"""The model floor: keyframes and their parameter values, motions, the rigid projection, shapes and sweeps.

Value objects only: what a motion *is* and how it evaluates, with no objective
and no solver. Everything here imports only :mod:`affmotion._kernel` and the
foundation (the one exception is a motion's notebook display, which reaches the
plotting floor when a notebook asks for it).
"""
