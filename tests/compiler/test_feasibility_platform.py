"""Physically impossible tasks of the hostile-input campaign (issue #35) are refused at
compile time, located, exit 2, nothing written: a part over the payload, a grip too weak
for the part, a fixed part picked up, a fixture over the robot's base, a holder too small
for its part, overlapping fixtures however unsure, a socket as large as its board, a mesh
scaled past the bounds table, a button too stiff to press or travelling past its housing.
Each edits an example into one impossible variant and compiles it for real."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.compiler.test_cli_bad_input import compile_expect_error, edit, has_location
from tests.conftest import EXAMPLES

SHANK = "- {id: shank, pose: {pos: [0, 0, 0.02], quat_wxyz: [0, 1, 0, 0]}}"
HOLDER = "pos: [0.45, -0.15, 0.015], quat_wxyz: [1, 0, 0, 0]}"
TETRA = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n"

DRILL_CASES = {
    "payload": ([("mass: 0.03", "mass: 4.0")], ["weighs 4 kg", "payload is 3 kg"]),
    "weak grip": (
        [("mass: 0.03", "mass: 0.3"), (SHANK, SHANK[:-1] + ", force_n: 0.01}")],
        ["grip holds at most", "2.94 N"],
    ),
    "fixed part picked up": (
        [("  - id: drill_bit\n    class: drill_bit\n", "  - id: drill_bit\n    class: drill_bit\n"
          "    fixed: true\n")],
        ["which is fixed: true"],
    ),
    "fixture over the base": (
        [("size: [0.1, 0.1, 0.05]", "size: [2.0, 2.0, 0.05]")],
        ["into the robot's base"],
    ),
    "holder too small for the bit": (
        [("diameter: 0.0095, depth: 0.02", "diameter: 0.0072, depth: 0.02")],
        ["stands in the 7.20 mm bore 'bit_holder.socket_bore'", "too small to hold it"],
    ),
    "overlapping fixtures, very unsure": (
        [(HOLDER, "pos: [0.53, 0.15, 0.015], quat_wxyz: [1, 0, 0, 0]}"),
         ("pose_sigma_m: 0.0005, pose_sigma_deg: 0.2", "pose_sigma_m: 0.1, pose_sigma_deg: 45")],
        ["overlaps object"],
    ),
    "socket larger than its board": (
        [
            (
                "diameter: 0.0095, depth: 0.02, chamfer: 0.001}",
                "diameter: 0.0095, depth: 0.02, chamfer: 0.001}\n"
                "      - {id: tray, type: socket, pose: {pos: [0.0, 0.025, -0.015], "
                "quat_wxyz: [1, 0, 0, 0]},\n"
                "         width: 0.08, length: 0.008, depth: 0.002}",
            )
        ],
        ["is larger than the face of 'bit_holder'"],
    ),
    "socket as large as its board": (
        [("diameter: 0.0095, depth: 0.02, chamfer: 0.001}",
          "diameter: 0.0095, depth: 0.02, chamfer: 0.001}\n"
          "      - {id: tray, type: socket, pose: {pos: [0, 0, -0.015], quat_wxyz: [1, 0, 0, 0]},\n"
          "         width: 0.06, length: 0.06, depth: 0.002}")],
        ["is as large as the face of 'bit_holder'"],
    ),
}  # fmt: skip


@pytest.mark.parametrize("case", list(DRILL_CASES))
def test_impossible_drill_variant_is_refused_located(drill_dir: Path, case: str) -> None:
    edits, fragments = DRILL_CASES[case]
    for old, new in edits:
        edit(drill_dir / "scene.yaml", old, new)
    text = compile_expect_error(drill_dir / "task.yaml", *fragments)
    assert has_location(text, "scene.yaml") or has_location(text, "task.yaml"), text


@pytest.mark.parametrize(
    ("scale", "vertex", "span"), [(1000.0, "0.01", "20 m"), (1.0, "1e33", "2e+33 m")]
)
def test_a_mesh_past_the_bounds_table_is_refused(
    drill_dir: Path, scale: float, vertex: str, span: str
) -> None:
    (drill_dir / "bit.obj").write_text(TETRA.replace("v 0.01 0 0", f"v {vertex} 0 0"))
    edit(
        drill_dir / "scene.yaml",
        "geometry: {type: box, size: [0.1, 0.1, 0.05]}",
        f"geometry: {{type: mesh, path: bit.obj, scale: {scale}}}",
    )
    text = compile_expect_error(drill_dir / "task.yaml", f"spans {span}")
    assert has_location(text, "scene.yaml"), text


@pytest.fixture
def button_dir(tmp_path: Path) -> Path:
    d = tmp_path / "press"
    shutil.copytree(EXAMPLES / "press_button", d)
    return d


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ("stiffness: 800.0", "stiffness: 1000000.0", "needs 5e+03 N to reach its stop"),
        (
            "travel: 0.005, stiffness: 800.0",
            "travel: 1.0, stiffness: 1.0",
            "travels 1 m",
        ),
    ],
)
def test_an_impossible_button_is_refused(
    button_dir: Path, old: str, new: str, fragment: str
) -> None:
    t = button_dir / "task.yaml"
    edit(t, old, new)
    text = compile_expect_error(t, fragment)
    assert has_location(text, "task.yaml"), text
