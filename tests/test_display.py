"""The notebook view of a motion: a self-animating SVG whose frames are the motion's poses."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from affmotion import Shape, examples, interpolate
from affmotion.plotting.display import _outline, motion_html

SVG = "{http://www.w3.org/2000/svg}"


def frames_of(element):
    animate = element.find(f"{SVG}animate")
    return [
        np.array([[float(v) for v in p.split(",")] for p in frame.split()])
        for frame in animate.get("values").split(";")
    ]


@pytest.mark.parametrize("name", ["fig3", "fig4"])
def test_the_animation_follows_the_motion(name):
    ex = examples.get(name)
    keys = ex.keyframes.with_times("uniform")
    motion = interpolate(keys)
    svg = motion_html(motion, ex.shape, frames=9, width=400, height=300)
    root = ET.fromstring(svg)
    assert root.tag == f"{SVG}svg" and root.get("width") == "400"
    animated = [e for e in root.iter(f"{SVG}polyline") if e.find(f"{SVG}animate") is not None]
    assert animated and all(len(frames_of(e)) == 9 for e in animated)
    # Independent check: the pixel positions are one affine image (the view) of the moved points.
    t = np.linspace(*motion.domain, 9)
    for element, line in zip(animated, _outline(ex.shape)):
        pixels = np.concatenate(frames_of(element))  # (9 N, 2)
        world = motion.apply(line, t).reshape(-1, keys.dim)
        design = np.column_stack([world, np.ones(len(world))])
        fit, *_ = np.linalg.lstsq(design, pixels, rcond=None)
        assert np.abs(design @ fit - pixels).max() < 0.1  # the SVG rounds to 0.1 px (a wrong frame is off by pixels)
    assert "<script" not in svg


def test_repr_html_of_a_motion_and_options():
    keys = examples.get("fig7").keyframes.with_times("centripetal")
    motion = interpolate(keys)
    svg = motion._repr_html_()
    assert svg.startswith("<svg") and 'repeatCount="indefinite"' in svg
    assert len(re.findall("<animate ", svg)) == 18  # the triangulated cube's 12 edges and 6 diagonals
    big = motion_html(motion, Shape.primitive("ellipsoid", radii=(1, 2, 3)))
    assert len(re.findall("<animate ", big)) == 12  # a fine mesh: its bounding box instead
    with pytest.raises(ValueError, match="frames"):
        motion_html(motion, frames=1)
