"""Target objects: the built-in training and held-out sets, and user-supplied sets.

Every object is one task of the benchmark. A set is a YAML or JSON list of entries
``{name, shape, size, colour, mass}``; see ``objects/train.yaml`` for the units.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import yaml

SHAPES = {"box": 3, "cylinder": 2, "sphere": 1}  # shape -> number of size parameters
# Named colours keep sets readable; the red of the marker is deliberately absent so no object
# can be confused with it in the top view.
COLOURS = {
    "blue": (0.15, 0.35, 0.85),
    "green": (0.15, 0.65, 0.25),
    "yellow": (0.95, 0.85, 0.15),
    "orange": (0.95, 0.55, 0.10),
    "purple": (0.55, 0.25, 0.75),
    "cyan": (0.15, 0.80, 0.85),
    "white": (0.95, 0.95, 0.95),
    "pink": (0.95, 0.50, 0.70),
    "brown": (0.50, 0.32, 0.18),
    "grey": (0.50, 0.50, 0.50),
}
# The Robotiq 2F-85 opens to 85 mm, but its pads close on an arc: measured in this scene, wider
# objects (boxes across the fingers, spheres) squeeze out of the grasp. Keep to what it holds.
# Near the limit the first grasp often slips (the expert then grasps again): single grasps in the
# expert's clean episodes, session 9, were 24/24 for boxes and cylinders at 0.020, 21/24 and 22/24
# at 0.021, 6/12 and 15/24 at 0.022; spheres held at 0.022 (12/12). test.yaml stays at 0.020.
MAX_GRASP_HALF_WIDTH = 0.022
MIN_HALF_SIZE = 0.010
BUILTIN_SETS = ("train", "test")


@dataclass(frozen=True)
class ObjectSpec:
    name: str
    shape: str
    size: tuple[float, ...]
    rgb: tuple[float, float, float]
    mass: float

    @property
    def half_height(self) -> float:
        """Height of the object's centre above the table when it stands upright."""
        return self.size[2] if self.shape == "box" else self.size[1] if self.shape == "cylinder" else self.size[0]

    @property
    def half_width(self) -> float:
        """Largest horizontal half-extent: what the gripper must open around and the basket hold."""
        return max(self.size[:2]) if self.shape == "box" else self.size[0]

    @property
    def task_description(self) -> str:
        return f"pick up the {self.name}, place it in the basket, push the basket onto the red marker"


class ObjectSetError(ValueError):
    pass


def _parse_entry(entry: object, index: int, source: str) -> ObjectSpec:
    where = f"{source}, entry {index}"
    if not isinstance(entry, dict):
        raise ObjectSetError(f"{where}: expected a mapping with name/shape/size/colour/mass, got {entry!r}")
    missing = [k for k in ("name", "shape", "size", "colour", "mass") if k not in entry]
    if missing:
        raise ObjectSetError(f"{where} ({entry.get('name', '?')}): missing {', '.join(missing)}")
    name = str(entry["name"])
    where = f"{source}, entry {index} ({name!r})"
    shape = entry["shape"]
    if shape not in SHAPES:
        raise ObjectSetError(f"{where}: shape {shape!r} is not one of {sorted(SHAPES)}")
    size = entry["size"]
    if not isinstance(size, (list, tuple)) or len(size) != SHAPES[shape]:
        raise ObjectSetError(f"{where}: a {shape} needs size as a list of {SHAPES[shape]} numbers, got {size!r}")
    try:
        size = tuple(float(s) for s in size)
    except (TypeError, ValueError):
        raise ObjectSetError(f"{where}: size {size!r} must be numbers (metres)") from None
    if min(size) < MIN_HALF_SIZE:
        raise ObjectSetError(f"{where}: size {size} has a part below {MIN_HALF_SIZE} m; the gripper cannot hold it")
    # Boxes stand aligned with the fingers, which close along y: only that extent is gripped.
    grip_half = size[1] if shape == "box" else size[0]
    if grip_half > MAX_GRASP_HALF_WIDTH:
        raise ObjectSetError(
            f"{where}: half-width {grip_half} m across the fingers exceeds {MAX_GRASP_HALF_WIDTH} m, "
            "more than the gripper holds reliably"
        )
    colour = entry["colour"]
    if isinstance(colour, str):
        if colour not in COLOURS:
            raise ObjectSetError(f"{where}: colour {colour!r} is not one of {sorted(COLOURS)} (or give [r, g, b])")
        rgb = COLOURS[colour]
    else:
        try:
            rgb = tuple(float(c) for c in colour)
        except (TypeError, ValueError):
            raise ObjectSetError(f"{where}: colour {colour!r} must be a name or [r, g, b] in [0, 1]") from None
        if len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb):
            raise ObjectSetError(f"{where}: colour {colour!r} must be [r, g, b] with each in [0, 1]")
    try:
        mass = float(entry["mass"])
    except (TypeError, ValueError):
        raise ObjectSetError(f"{where}: mass {entry['mass']!r} must be a number (kg)") from None
    if not 0.005 <= mass <= 0.5:
        raise ObjectSetError(f"{where}: mass {mass} kg is outside [0.005, 0.5] kg that the gripper can carry")
    return ObjectSpec(name=name, shape=shape, size=size, rgb=rgb, mass=mass)


def load_object_set(name_or_path: str | Path) -> list[ObjectSpec]:
    """``"train"``, ``"test"`` or the path of a YAML/JSON file with a list of objects."""
    if str(name_or_path) in BUILTIN_SETS:
        path = Path(__file__).parent / "objects" / f"{name_or_path}.yaml"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ObjectSetError(
                f"object set {str(name_or_path)!r} is neither a built-in set {BUILTIN_SETS} nor an existing file"
            )
    text = path.read_text()
    try:
        entries = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (json.JSONDecodeError, yaml.YAMLError) as err:
        raise ObjectSetError(f"{path}: not valid {'JSON' if path.suffix == '.json' else 'YAML'}: {err}") from None
    if not isinstance(entries, list) or not entries:
        raise ObjectSetError(f"{path}: expected a non-empty list of objects")
    objects = [_parse_entry(entry, i, str(path)) for i, entry in enumerate(entries)]
    names = [o.name for o in objects]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ObjectSetError(f"{path}: object names must be unique (they name tasks); repeated: {duplicates}")
    return objects
