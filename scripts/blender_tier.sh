#!/usr/bin/env bash
# The optional Blender tier: the add-on and the exports checked in Blender 5.0.1 itself.
#
# Makes .bpy-venv/ (ignored by git) with CPython 3.11 and bpy 5.0.1 (Blender as a Python module, a
# 374 MB wheel for CPython 3.11 only) and what affmotion needs inside Blender, then runs the tests
# that use it: tests/test_blender_addon.py (skipped in the ordinary suite when .bpy-venv/ is absent).
#   scripts/blender_tier.sh            # from the repository's root, after `make test` made .venv/
#   PYTHON311=/usr/bin/python3.11 scripts/blender_tier.sh
# Measured here: 6 s to download the wheel, 51 s to install it and the rest, 30 s for the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON311=${PYTHON311:-python3.11}
if [ ! -x .bpy-venv/bin/.installed ]; then
    # An optional tier: where the wheel cannot be had (no network, no CPython 3.11), say so and skip it;
    # once installed, its tests must pass.
    if ! { "$PYTHON311" -m venv .bpy-venv &&
        .bpy-venv/bin/python -m pip install --quiet bpy==5.0.1 numpy scipy threadpoolctl tqdm numba pygltflib; }; then
        echo "blender tier: skipped (could not install bpy 5.0.1 into .bpy-venv/)" >&2
        exit 0
    fi
    touch .bpy-venv/bin/.installed
fi
AFFMOTION_BPY_PYTHON="$PWD/.bpy-venv/bin/python" .venv/bin/python -m pytest -q -p no:cacheprovider \
    tests/test_blender_addon.py -rs
