"""Schema errors do not hide the rest: the task without the stages that have errors.

When a task file fails to load only because of errors inside some of its written-out
stages, those stages are dropped (positions of the others kept: the file's own lines) and
the rest is loaded again, so the scene and the other stages are still checked. Rules that
follow the task from stage to stage (:data:`~costream_compiler.lint.rules.WHOLE_TASK_RULES`:
the gripper, the part in the hand, the compile) are not run on such a task: a dropped
grasp would make every later stage look wrong.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path

from costream_compiler.errors import Diagnostic, InputError
from costream_compiler.loader import LoadedTask, load_task_yaml
from costream_compiler.yaml_loader import LoadedYaml, YamlPath

_STAGE = re.compile(r"^stages\[(\d+)\]")
MAX_ROUNDS = 5


def stages_with_errors(diags: list[Diagnostic], task_file: str) -> set[int] | None:
    """Indices of the written-out stages the diagnostics are in; None when one is
    elsewhere (the scene, the template call, the top level): nothing to salvage."""
    out: set[int] = set()
    for d in diags:
        loc = d.location
        m = _STAGE.match(loc.yaml_path) if loc is not None and loc.file == task_file else None
        if m is None:
            return None
        out.add(int(m.group(1)))
    return out


def without_stages(y: LoadedYaml, drop: set[int]) -> tuple[LoadedYaml, list[int]]:
    """``y`` with ``stages[i]`` for ``i`` in ``drop`` removed; and the original index of
    each stage kept."""
    stages = y.data.get("stages") if isinstance(y.data, dict) else None
    if not isinstance(stages, list):
        return y, []
    kept = [i for i in range(len(stages)) if i not in drop]
    new_index = {old: new for new, old in enumerate(kept)}

    def move(table: dict[YamlPath, object]) -> dict[YamlPath, object]:
        out: dict[YamlPath, object] = {}
        for path, v in table.items():
            if len(path) >= 2 and path[0] == "stages" and isinstance(path[1], int):
                if path[1] in drop:
                    continue
                path = ("stages", new_index[path[1]], *path[2:])
            out[path] = v
        return out

    data = dict(y.data) | {"stages": [stages[i] for i in kept]}
    return (
        LoadedYaml(
            y.file,
            data,
            move(y.marks),
            move(y.spans),
            move(y.key_spans),
            y.text,  # type: ignore[arg-type]
        ),
        kept,
    )


@dataclass
class Salvaged:
    """What loaded of a task with errors in some stages."""

    task: LoadedTask | None  #: None: nothing could be loaded
    kept: list[int]  #: original index of each stage of ``task``
    #: errors found once the first ones' stages were dropped (paths in the file's indices)
    more: list[Diagnostic] = field(default_factory=list)


def salvage(path: Path, text: str, task_yaml: LoadedYaml, err: InputError) -> Salvaged | None:
    """The task loaded without the stages that have errors, or None when the errors are
    not all inside written-out stages."""
    drop: set[int] = set()
    kept: list[int] = []
    more: list[Diagnostic] = []
    for _ in range(MAX_ROUNDS):
        bad = stages_with_errors(err.diagnostics, task_yaml.file)
        if not bad:
            return None if not drop else Salvaged(None, kept, more)
        drop |= {kept[i] for i in bad} if kept else bad
        reduced, kept = without_stages(task_yaml, drop)
        if not kept:
            return Salvaged(None, kept, more)
        try:
            return Salvaged(load_task_yaml(path, text, reduced), kept, more)
        except InputError as e:
            err = e
            for d in e.diagnostics:
                if d.location is not None:
                    d.location = replace(
                        d.location, yaml_path=restore_stage_index(d.location.yaml_path, kept)
                    )
            more += e.diagnostics
            # the next round reads the indices of this reduced task
            err = InputError(
                [
                    replace(d, location=replace(d.location, yaml_path=_reduced(d, kept)))
                    if d.location is not None
                    else d
                    for d in e.diagnostics
                ]
            )
    return Salvaged(None, kept, more)


def _reduced(d: Diagnostic, kept: list[int]) -> str:
    assert d.location is not None
    back = {old: new for new, old in enumerate(kept)}
    return _STAGE.sub(lambda m: f"stages[{back[int(m.group(1))]}]", d.location.yaml_path, count=1)


def restore_stage_index(path: str, kept: list[int]) -> str:
    """``stages[1].x`` of the reduced task -> ``stages[3].x`` of the file."""
    return _STAGE.sub(lambda m: f"stages[{kept[int(m.group(1))]}]", path, count=1)
