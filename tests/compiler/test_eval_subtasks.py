"""The evaluation table counts an assembly's subtasks too: one row per judged stage."""

from __future__ import annotations

from costream_compiler.evaluation.runner import table_markdown, tabulate


def _rec(seed: int, ok: dict[str, bool]) -> dict:
    checks = [{"stage": st, "ok": v} for st, v in ok.items()]
    return {
        "task": "asm",
        "condition": "full",
        "seed": seed,
        "success": all(ok.values()) and len(ok) == 3,
        "failed_stage": None,
        "sim_unstable": False,
        "judge": {"checks": checks},
    }


def test_subtask_rows_count_each_judged_stage_and_a_stage_that_never_ran_as_failed() -> None:
    recs = [
        _rec(0, {"cpu_place": True, "ram_latch": True, "gpu_insert": True}),
        _rec(1, {"cpu_place": True, "ram_latch": False}),  # stopped before the GPU
        _rec(2, {"cpu_place": False}),
    ]
    rows = {r["task"]: r["full"] for r in tabulate(recs, ["full"])["rows"]}
    assert (rows["asm"]["successes"], rows["asm"]["trials"]) == (1, 3)
    assert rows["asm / cpu_place"]["successes"] == 2
    assert rows["asm / ram_latch"]["successes"] == 1
    assert (rows["asm / gpu_insert"]["successes"], rows["asm / gpu_insert"]["trials"]) == (1, 3)
    assert "| asm / ram_latch | 1/3" in table_markdown(tabulate(recs, ["full"]), [])


def test_a_task_judged_at_one_stage_gets_no_subtask_rows() -> None:
    recs = [_rec(0, {"insert": True})]
    assert [r["task"] for r in tabulate(recs, ["full"])["rows"]] == ["asm"]
