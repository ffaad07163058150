"""Shape families: the groups of object kinds the catalogue's evaluation tables report by."""

from __future__ import annotations

# kind -> shape family of the evaluation tables.
FAMILIES = {
    "box": "box",
    "cube": "cube",
    "plate": "plate",
    "hex_prism": "prism",
    "tri_prism": "prism",
    "prism": "prism",
    "cone": "cone",
    "cylinder": "cylinder",
    "sphere": "sphere",
    "capsule": "capsule",
    "can": "tall_cylinder",
    "bottle": "bottle",
    "blob": "organic",
    "shape_sorter": "concave",
    "mug": "mug",
    "cup": "mug",
    "bowl": "bowl",
    "duck": "organic",
    "teddy": "organic",
    "bunny": "organic",
    "lego": "organic",
    "random_urdf": "organic",
}


def family_of(kind: str) -> str:
    """The shape family of an object kind (the kind itself when it has none)."""
    return FAMILIES.get(kind, kind)
