"""A task written as a list of stage templates (the CPU -> RAM -> GPU assembly): the
expansions run in order, each call's stage names prefixed with its object (or its stated
prefix), and an error in any call is located in the template it expands and the task line
of that call."""

from __future__ import annotations

import shutil
from pathlib import Path

from costream_compiler.compiler import compile_task
from tests.compiler.test_cli_bad_input import compile_expect_error, edit
from tests.conftest import EXAMPLES


def _copy(tmp_path: Path) -> Path:
    dst = tmp_path / "pc_assembly"
    shutil.copytree(EXAMPLES / "pc_assembly", dst)
    return dst


def test_the_assembly_expands_three_templates_in_order_with_prefixed_names() -> None:
    plan = compile_task(EXAMPLES / "pc_assembly" / "task.yaml")
    names = [st.name for st in plan.stages]
    assert names[0] == "cpu_pre_grasp" and "ram_latch" in names and names[-1] == "gpu_retreat"
    assert names.index("cpu_retreat") < names.index("ram_pre_grasp") < names.index("gpu_pre_grasp")
    # only the object-centric constraints change: the same stage kinds repeat per part
    held = {st.held_object.id for st in plan.stages if st.held_object}
    assert held == {"cpu", "ram", "gpu"}
    targets = {st.target for st in plan.stages if st.kind in ("place", "insert", "press")}
    assert targets == {"motherboard.cpu_socket", "motherboard.dimm_slot", "motherboard.pcie_top"}


def test_an_error_in_the_second_call_is_located_at_that_call(tmp_path: Path) -> None:
    d = _copy(tmp_path)
    edit(d / "task.yaml", "target: motherboard.dimm_slot", "target: motherboard.dimm_slots")
    out = compile_expect_error(d / "task.yaml", "dimm_slots")
    line = int(out.split("task.yaml:")[1].split(":")[0])
    # under the bad value, in the second call's params
    assert "dimm_slots" in (d / "task.yaml").read_text().splitlines()[line - 1]
    assert "template[1].params.target" in out


def test_two_calls_with_one_prefix_collide_by_name(tmp_path: Path) -> None:
    d = _copy(tmp_path)
    edit(d / "task.yaml", "  - name: press_latch\n", "  - name: press_latch\n    prefix: cpu\n")
    compile_expect_error(d / "task.yaml", "duplicate stage name 'cpu_pre_grasp'")
