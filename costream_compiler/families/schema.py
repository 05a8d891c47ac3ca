"""Family descriptions: the typed schema of ``families/*.yaml`` (insertion, placement,
pressing), and :func:`load_family`, which refuses a description that cannot be drawn or
describes what the platform cannot do (a clearance below zero, a part heavier than the arm's
payload or wider than the gripper opens, a range whose minimum is above its maximum, a
fixture out of reach) with a located message (file:line:column: field path), before any
task is written.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

import yaml
from pydantic import Field

from costream_compiler.errors import Diagnostic, InputError
from costream_compiler.families.quantities import Quantity, bounds, choices_of
from costream_compiler.schema.common import Identifier, StrictModel
from costream_compiler.validation import validate_model
from costream_compiler.yaml_loader import LoadedYaml, load_yaml_file

#: Panda's maximum reach from the base axis, m (Franka datasheet: 855 mm).
REACH_M: dict[str, float] = {"franka_panda": 0.855, "franka_fr3": 0.855}
#: The grasp frame sits this far below the part's top (the pads over its upper end), m.
GRASP_FROM_TOP_M = 0.015
#: The closed fingertips reach this far past the TCP along its z (the Franka Hand), m.
FINGERTIP_REACH_M = 0.009
#: What the fingertips keep clear of a face the part goes into or stands in, m.
FINGER_CLEARANCE_M = 0.005

Platform = Literal["franka_panda", "franka_fr3"]

GeometrySourceKindName = Literal["calibrated_fixture", "template", "estimated"]


class Sigma(StrictModel):
    """A geometry source's stated noise: each a number or a range drawn per variant."""

    pose_sigma_m: Quantity
    pose_sigma_deg: Quantity


class GeometrySourceDraw(StrictModel):
    kind: choices_of("calibrated_fixture", "template", "estimated")
    sigma: dict[GeometrySourceKindName, Sigma] = Field(
        description="the noise each kind states (every kind drawn must have one)"
    )


class Placement(StrictModel):
    """Where a fixture stands on the table: its centre's x, y (world, m) and its turn about
    the world z from facing the robot base (degrees)."""

    x_m: Quantity
    y_m: Quantity
    yaw_deg: Quantity = 0.0


# ---- insertion --------------------------------------------------------------------------


class PlugDims(StrictModel):
    width_m: Quantity = Field(description="the plug's long side (across the port's width)")
    thickness_m: Quantity = Field(description="the plug's thin side (between the fingers)")


class InsertionPart(StrictModel):
    shape: choices_of("cylinder", "square_box", "rect_box", "plug")
    width_m: Quantity = Field(
        description="cylinder: diameter; square_box: side; rect_box: the short side "
        "(between the fingers)"
    )
    rect_aspect: Quantity = Field(1.6, description="rect_box: long side / short side")
    plug: PlugDims | None = None
    length_m: Quantity = Field(description="along the insertion axis")
    mass_kg: Quantity


class Cavity(StrictModel):
    clearance_m: Quantity = Field(
        description="diametral play: the cavity's width less the part's, on each side pair"
    )
    chamfer_m: Quantity = Field(description="45 deg chamfer round the mouth (0: sharp)")
    depth_m: Quantity = Field(description="insertion depth past the mouth")
    floor_m: Quantity = Field(0.008, description="the cavity runs this much deeper than depth_m")
    axis: choices_of("vertical", "tilted", "horizontal")
    tilt_deg: Quantity = Field(30.0, description="tilted: the cavity axis from the vertical")
    mouth_height_m: Quantity = Field(
        0.14, description="horizontal: the mouth's centre above the table"
    )


class Pickup(StrictModel):
    source: choices_of("holder", "table")
    x_m: Quantity
    y_m: Quantity
    yaw_deg: Quantity = Field(0.0, description="the holder's or part's turn from facing the base")
    holder_clearance_m: Quantity = Field(0.0015, description="the holder seat's diametral play")
    holder_depth_m: Quantity = Field(0.02, description="how deep the part stands in its holder")
    part_sigma: Sigma


class InsertionFamily(StrictModel):
    family: Literal["insertion"]
    description: str = ""
    platform: Platform = "franka_panda"
    template: Identifier = Field(description="the public stage template the tasks are written with")
    part: InsertionPart
    cavity: Cavity
    fixture: Placement
    geometry_source: GeometrySourceDraw
    pickup: Pickup
    residual_bounds: Literal["tight", "medium", "loose"] = "loose"


# ---- placement --------------------------------------------------------------------------


class PlacementObject(StrictModel):
    shape: choices_of("cylinder", "box")
    width_m: Quantity = Field(description="cylinder: diameter; box: the side between the fingers")
    height_m: Quantity
    mass_kg: Quantity
    grasp_force_n: Quantity = 20.0
    x_m: Quantity
    y_m: Quantity


class PlacementTarget(StrictModel):
    shape: choices_of("round", "square")
    width_m: Quantity = Field(description="round: diameter; square: side")
    thickness_m: Quantity = 0.012


class PlacementFamily(StrictModel):
    family: Literal["placement"]
    description: str = ""
    platform: Platform = "franka_panda"
    template: Identifier = Field(description="the public stage template the tasks are written with")
    object: PlacementObject
    target: PlacementTarget
    fixture: Placement
    geometry_source: GeometrySourceDraw


# ---- pressing ---------------------------------------------------------------------------


class Button(StrictModel):
    diameter_m: Quantity
    travel_m: Quantity
    stiffness_npm: Quantity
    stands_out_m: Quantity = Field(0.008, description="the cap's face above the housing at rest")
    press_depth_m: Quantity = 0.003


class Housing(StrictModel):
    axis: choices_of("vertical", "tilted")
    tilt_deg: Quantity = 20.0


class PressingFamily(StrictModel):
    family: Literal["pressing"]
    description: str = ""
    platform: Platform = "franka_panda"
    template: Identifier = Field(description="the public stage template the tasks are written with")
    button: Button
    housing: Housing
    fixture: Placement
    geometry_source: GeometrySourceDraw


Family = InsertionFamily | PlacementFamily | PressingFamily


# ---- loading and the physical checks ------------------------------------------------------


def _hardware(platform: str) -> dict:
    from costream_compiler.data import data_dir

    cal = yaml.safe_load((data_dir("profiles") / "platforms" / f"{platform}.yaml").read_text())
    return cal["hardware"]


def gripper_opening_m(platform: str) -> float:
    """The platform's gripper stroke (its calibration's ``hardware.gripper_max_width_m``)."""
    return float(_hardware(platform)["gripper_max_width_m"])


def payload_kg(platform: str) -> float:
    """The platform's rated payload (its calibration's ``hardware.payload_kg``; Franka's
    datasheets: 3 kg for the Panda and the FR3)."""
    return float(_hardware(platform)["payload_kg"])


class _Checks:
    """Collects located diagnostics about the description's ranges."""

    def __init__(self, loaded: LoadedYaml) -> None:
        self.loaded = loaded
        self.diags: list[Diagnostic] = []

    def refuse(self, path: tuple[str | int, ...], message: str) -> None:
        self.diags.append(Diagnostic(message, self.loaded.location(path), code="family"))

    def at_least(self, path: tuple[str, ...], q: object, lo: float, why: str) -> None:
        if bounds(q)[0] < lo:  # type: ignore[arg-type]
            self.refuse(path, f"minimum {bounds(q)[0]:g} is below {lo:g}: {why}")  # type: ignore[arg-type]

    def at_most(self, path: tuple[str, ...], q: object, hi: float, why: str) -> None:
        if bounds(q)[1] > hi:  # type: ignore[arg-type]
            self.refuse(path, f"maximum {bounds(q)[1]:g} is above {hi:g}: {why}")  # type: ignore[arg-type]


#: the template parameters each family's generator writes (its template must take them all,
#: and need no other)
WRITES: dict[str, tuple[str, ...]] = {
    "insertion": ("object", "grasp", "tool", "target", "depth_m", "residual_bounds"),
    "placement": ("object", "grasp", "target", "tool"),
    "pressing": ("target", "press_depth_m"),
}


def _check_template(c: _Checks, f: Family) -> None:
    from costream_compiler.templates import available_templates, template_info

    names = available_templates()
    if f.template not in names:
        c.diags.append(
            Diagnostic(
                f"unknown template {f.template!r}",
                c.loaded.location(("template",)),
                choices=names,
                code="family",
                given=f.template,
            )
        )
        return
    params = template_info(f.template).params
    writes = WRITES[f.family]
    missing = [p for p in writes if p not in params]
    needs = [n for n, p in params.items() if p.required and n not in writes]
    if missing or needs:
        what = f"takes no {', '.join(missing)}" if missing else f"needs {', '.join(needs)}"
        c.refuse(
            ("template",),
            f"template {f.template!r} {what}; the {f.family} generator writes {', '.join(writes)}",
        )


def _check_common(c: _Checks, f: Family) -> None:
    _check_template(c, f)
    reach = REACH_M[f.platform]
    xs, ys = bounds(f.fixture.x_m), bounds(f.fixture.y_m)
    far = math.hypot(max(abs(xs[0]), abs(xs[1])), max(abs(ys[0]), abs(ys[1])))
    if far > reach:
        c.refuse(
            ("fixture", "x_m"),
            f"the fixture may stand {far:.3f} m from the base axis, beyond the {f.platform}'s "
            f"{reach:g} m reach",
        )
    c.at_least(("fixture", "x_m"), f.fixture.x_m, 0.25, "the fixture would stand on the base")
    for kind in f.geometry_source.kind:
        if kind not in f.geometry_source.sigma:
            c.refuse(
                ("geometry_source", "sigma"),
                f"geometry source kind '{kind}' is drawn but has no sigma",
            )
    for kind, s in f.geometry_source.sigma.items():
        for name in ("pose_sigma_m", "pose_sigma_deg"):
            path = ("geometry_source", "sigma", kind, name)
            c.at_least(path, getattr(s, name), 0.0, "a standard deviation is never negative")


def _check_insertion(c: _Checks, f: InsertionFamily) -> None:
    p, cav = f.part, f.cavity
    payload = payload_kg(f.platform)
    c.at_least(("part", "mass_kg"), p.mass_kg, 1e-4, "a part has a mass")
    c.at_most(
        ("part", "mass_kg"),
        p.mass_kg,
        payload,
        f"heavier than the {f.platform}'s {payload:g} kg payload",
    )
    opening = gripper_opening_m(f.platform)
    c.at_least(("part", "width_m"), p.width_m, 1e-3, "a part is at least 1 mm across")
    c.at_least(("part", "rect_aspect"), p.rect_aspect, 1.0, "the long side / the short side")
    c.at_most(
        ("part", "width_m"),
        p.width_m,
        opening,
        f"the part does not fit the gripper's {opening * 1000:g} mm opening",
    )
    if "plug" in p.shape:
        if p.plug is None:
            c.refuse(("part", "shape", "plug"), "shape 'plug' is drawn: give part.plug")
        else:
            c.at_least(
                ("part", "plug", "thickness_m"),
                p.plug.thickness_m,
                1e-3,
                "a plug is at least 1 mm thick",
            )
            c.at_most(
                ("part", "plug", "thickness_m"),
                p.plug.thickness_m,
                opening,
                f"the plug does not fit the gripper's {opening * 1000:g} mm opening",
            )
            if bounds(p.plug.thickness_m)[1] > bounds(p.plug.width_m)[0]:
                c.refuse(
                    ("part", "plug", "thickness_m"), "a plug's thickness must stay below its width"
                )
    c.at_least(
        ("cavity", "clearance_m"),
        cav.clearance_m,
        0.0,
        "a clearance below zero: the part is wider than its cavity",
    )
    c.at_most(
        ("cavity", "clearance_m"),
        cav.clearance_m,
        0.005,
        "not an insertion (more than 5 mm of play)",
    )
    c.at_least(("cavity", "chamfer_m"), cav.chamfer_m, 0.0, "a chamfer is never negative")
    c.at_least(("cavity", "depth_m"), cav.depth_m, 0.002, "an insertion at least 2 mm deep")
    c.at_least(("cavity", "floor_m"), cav.floor_m, 0.0, "the cavity ends below the depth")
    c.at_least(("cavity", "tilt_deg"), cav.tilt_deg, 0.0, "a tilt from the vertical")
    c.at_most(("cavity", "tilt_deg"), cav.tilt_deg, 60.0, "a cavity tilted past 60 deg")
    c.at_least(
        ("cavity", "mouth_height_m"),
        cav.mouth_height_m,
        0.08,
        "the hand would touch the table beside a horizontal mouth",
    )
    # the part must stick out of the cavity far enough for the fingers to stay off the face
    room = bounds(p.length_m)[0] - GRASP_FROM_TOP_M - FINGERTIP_REACH_M - FINGER_CLEARANCE_M
    if bounds(cav.depth_m)[1] > room:
        c.refuse(
            ("cavity", "depth_m"),
            f"maximum {bounds(cav.depth_m)[1]:g} m is deeper than the shortest part "
            f"({bounds(p.length_m)[0]:g} m) leaves below the fingers ({room:.4f} m)",
        )
    if "holder" in f.pickup.source:
        if bounds(f.pickup.holder_depth_m)[1] > room:
            c.refuse(
                ("pickup", "holder_depth_m"),
                f"maximum {bounds(f.pickup.holder_depth_m)[1]:g} m: the fingers would reach "
                f"into the holder (the shortest part leaves {room:.4f} m below them)",
            )
        c.at_least(
            ("pickup", "holder_clearance_m"),
            f.pickup.holder_clearance_m,
            0.0,
            "a clearance below zero: the part is wider than its seat",
        )
        c.at_least(
            ("pickup", "holder_depth_m"),
            f.pickup.holder_depth_m,
            0.005,
            "a part stands at least 5 mm deep in its holder",
        )
    for name in ("pose_sigma_m", "pose_sigma_deg"):
        c.at_least(
            ("pickup", "part_sigma", name),
            getattr(f.pickup.part_sigma, name),
            0.0,
            "a standard deviation is never negative",
        )


def _check_placement(c: _Checks, f: PlacementFamily) -> None:
    o = f.object
    payload = payload_kg(f.platform)
    c.at_least(("object", "mass_kg"), o.mass_kg, 1e-4, "an object has a mass")
    c.at_most(
        ("object", "mass_kg"),
        o.mass_kg,
        payload,
        f"heavier than the {f.platform}'s {payload:g} kg payload",
    )
    opening = gripper_opening_m(f.platform)
    c.at_least(("object", "width_m"), o.width_m, 0.005, "an object at least 5 mm across")
    c.at_most(
        ("object", "width_m"),
        o.width_m,
        opening,
        f"the object does not fit the gripper's {opening * 1000:g} mm opening",
    )
    c.at_least(("object", "height_m"), o.height_m, 0.03, "the fingers need 30 mm of height")
    c.at_least(("object", "grasp_force_n"), o.grasp_force_n, 1.0, "a grip of at least 1 N")
    c.at_most(
        ("object", "grasp_force_n"),
        o.grasp_force_n,
        70.0,
        "more than the gripper's 70 N continuous force",
    )
    c.at_least(("target", "width_m"), f.target.width_m, 0.02, "a target at least 20 mm wide")
    c.at_least(("target", "thickness_m"), f.target.thickness_m, 0.002, "at least 2 mm thick")
    if bounds(f.target.width_m)[0] < bounds(o.width_m)[1] + 0.01:
        c.refuse(("target", "width_m"), "the target must be wider than the object by 10 mm")


def _check_pressing(c: _Checks, f: PressingFamily) -> None:
    b = f.button
    c.at_least(("button", "diameter_m"), b.diameter_m, 0.01, "a cap at least 10 mm across")
    c.at_most(("button", "diameter_m"), b.diameter_m, 0.08, "a cap at most 80 mm across")
    c.at_least(("button", "travel_m"), b.travel_m, 0.001, "a travel of at least 1 mm")
    c.at_most(
        ("button", "travel_m"),
        b.travel_m,
        FINGERTIP_REACH_M - 0.001,
        "the fingertips reach 9 mm past the TCP: the cap would stop under the palm",
    )
    c.at_least(("button", "stiffness_npm"), b.stiffness_npm, 1.0, "a spring stiffer than 1 N/m")
    c.at_least(
        ("button", "stands_out_m"), b.stands_out_m, 0.002, "the cap stands out of its housing"
    )
    c.at_least(("button", "press_depth_m"), b.press_depth_m, 0.0, "a press past the cap's face")
    c.at_least(("housing", "tilt_deg"), f.housing.tilt_deg, 0.0, "a tilt from the vertical")
    c.at_most(("housing", "tilt_deg"), f.housing.tilt_deg, 45.0, "a housing tilted past 45 deg")


def load_family(path: Path) -> Family:
    """Load and check ``path``; raises :class:`InputError` (exit 2) with located messages."""
    loaded = load_yaml_file(path, what="family description")
    if not isinstance(loaded.data, dict):
        raise InputError(Diagnostic("expected a mapping", loaded.location(()), code="family"))
    models = {
        "insertion": InsertionFamily,
        "placement": PlacementFamily,
        "pressing": PressingFamily,
    }
    name = loaded.data.get("family")
    if name not in models:
        missing = "family" not in loaded.data
        raise InputError(
            Diagnostic(
                "missing required field 'family'" if missing else f"unknown family {name!r}",
                loaded.location(() if missing else ("family",)),
                choices=sorted(models),
                code="family",
                given=name if isinstance(name, str) else None,
            )
        )
    spec = validate_model(models[name], loaded)
    c = _Checks(loaded)
    _check_common(c, spec)
    if isinstance(spec, InsertionFamily):
        _check_insertion(c, spec)
    elif isinstance(spec, PlacementFamily):
        _check_placement(c, spec)
    else:
        _check_pressing(c, spec)
    if c.diags:
        raise InputError(c.diags)
    return spec
