"""What the scene's bodies look like, without visual shapes of their own.

PyBullet draws a body that has no visual shapes with its collision shapes, in the GUI and in
TinyRenderer alike. The arms, the rope and the shaft draw that way: their visual shapes would
repeat their collision shapes, and building them is half of building the rope and a third of
loading an arm (once per scene, and a shaft once per trial of the winding task). The colours
are set on the drawn shapes instead; they change nothing in the physics. (The table keeps its
visual box: it collides as a plane.)
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ElementTree
from collections.abc import Sequence

import pybullet as p

# Loads a URDF without building its <visual> shapes: it is drawn by its collision shapes.
URDF_FLAGS = p.URDF_IGNORE_VISUAL_SHAPES


@functools.cache
def urdf_colors(path: str) -> tuple[tuple[str, tuple[float, ...]], ...]:
    """(link name, rgba) of every <visual> of the URDF at `path`, in file order (links without
    a colour are left out). Read once per process."""
    root = ElementTree.parse(path).getroot()
    named = {
        material.get("name"): rgba
        for material in root.findall("material")
        if (rgba := _rgba(material)) is not None
    }
    colors = []
    for link in root.findall("link"):
        for visual in link.findall("visual"):
            material = visual.find("material")
            if material is None:
                continue
            rgba = _rgba(material) or named.get(material.get("name"))
            if rgba is not None:
                colors.append((link.attrib["name"], rgba))
    return tuple(colors)


def color_urdf_body(client: int, body: int, path: str, links: dict[str, int]) -> None:
    """Give the shapes a body loaded from the URDF at `path` is drawn with their <visual>'s
    colours; `links` maps link names to PyBullet link indices (the base is -1). The k-th
    <visual> of a link colours its k-th collision shape, which the asset layout test checks to
    be the same geometry."""
    shape_of: dict[str, int] = {}
    for name, rgba in urdf_colors(path):
        shape = shape_of[name] = shape_of.get(name, -1) + 1
        p.changeVisualShape(
            body, links[name], shapeIndex=shape, rgbaColor=rgba, physicsClientId=client
        )


def color_body(client: int, body: int, links: Sequence[int], rgba: Sequence[float]) -> None:
    """Draw `links` of `body` (-1 for the base) in one colour."""
    for link in links:
        p.changeVisualShape(body, link, rgbaColor=list(rgba), physicsClientId=client)


def _rgba(material: ElementTree.Element) -> tuple[float, ...] | None:
    """The rgba of the material's <color>; None where it has none."""
    color = material.find("color")
    if color is None:
        return None
    return tuple(float(value) for value in color.attrib["rgba"].split())
