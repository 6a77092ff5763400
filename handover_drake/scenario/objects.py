"""The objects a scenario can hand over, read from their model files (``models/*.sdf``).

Each shipped object model is the one source of its mass and size: :data:`OBJECTS` holds,
per name, the file, the mass (kg, the sum of the model's ``<mass>`` elements) and the
collision shape's half width across the gripper's closing axis and half length along the
object's long axis (its z), m: a cylinder's radius and half length, a box's half x and half
z. Reading XML needs no plant, so a scenario loads and checks without building one.
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET

from handover_drake.errors import ScenarioError
from handover_drake.models import models_dir

#: The shipped objects (section 6 and figures 12-14), by scenario name.
OBJECT_NAMES = ("cylinder_300g", "cuboid_100g", "cylinder_1kg")


@dataclasses.dataclass(frozen=True)
class ObjectModel:
    """A shipped object: its model file, mass (kg) and half sizes (m)."""

    name: str
    file: str
    mass: float
    half_width: float
    half_length: float


def read_object_model(name: str) -> ObjectModel:
    """The :class:`ObjectModel` of ``models/NAME.sdf`` (one link, a cylinder or box
    collision)."""
    path = models_dir() / f"{name}.sdf"
    if not path.is_file():
        raise ScenarioError(f"object {name!r} has no model file {path.name}")
    root = ET.parse(path).getroot()
    mass = sum(float(m.text) for m in root.iter("mass"))
    shape = root.find(".//collision/geometry")
    cylinder, box = shape.find("cylinder"), shape.find("box")
    if cylinder is not None:
        half_width = float(cylinder.find("radius").text)
        half_length = 0.5 * float(cylinder.find("length").text)
    elif box is not None:
        sx, _, sz = (float(v) for v in box.find("size").text.split())
        half_width, half_length = 0.5 * sx, 0.5 * sz
    else:
        raise ScenarioError(f"{path.name}: the object's collision must be a cylinder or a box")
    return ObjectModel(name, path.name, float(mass), half_width, half_length)


OBJECTS: dict[str, ObjectModel] = {name: read_object_model(name) for name in OBJECT_NAMES}


def held_mass(scenario) -> float:
    """The mass of the object the giver holds, kg (the scenario's ``object_mass`` if set)."""
    return float(scenario.object_mass or OBJECTS[scenario.object].mass)
