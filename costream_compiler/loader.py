"""Load a task file into a :class:`ResolvedTask`, with every input check located.

Steps: safe YAML (positions kept) → ``TaskFile`` schema → read the scene file (a path
relative to the task's folder, which it may not leave) → expand a stage template →
``ResolvedTask`` schema → cross-reference checks (duplicate names, unknown objects,
parts or frames, frame cycles, held object).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, replace
from pathlib import Path

from pydantic import RootModel

from costream_compiler.errors import Diagnostic, InputError, SourceLocation
from costream_compiler.frames import FrameResolver
from costream_compiler.profiles import file_sha256
from costream_compiler.schema.scene import Scene
from costream_compiler.schema.stage import Stage
from costream_compiler.schema.task import ResolvedTask, TaskFile, TemplateCall
from costream_compiler.validation import validate_model
from costream_compiler.yaml_loader import (
    LoadedYaml,
    load_yaml_file,
    load_yaml_text,
    read_text_checked,
)


class _StageList(RootModel[list[Stage]]):
    pass


@dataclass
class LoadedTask:
    """A validated task plus where each part came from (for errors and provenance)."""

    task: ResolvedTask
    task_path: Path
    task_yaml: LoadedYaml
    scene_yaml: LoadedYaml
    scene_prefix: tuple[str | int, ...]
    stages_yaml: LoadedYaml
    stages_prefix: tuple[str | int, ...]
    sources: dict[str, str] = field(default_factory=dict)  # name -> sha256
    #: where each run of stages came from when a list of templates was expanded:
    #: (first stage index, its expansion); empty: all from ``stages_yaml``
    stage_segments: list[tuple[int, LoadedYaml]] = field(default_factory=list)
    #: the template calls the stages were expanded from (empty: stages written out)
    template_sites: list[TemplateSite] = field(default_factory=list)

    def stage_location(self, index: int, *path: str | int):  # type: ignore[no-untyped-def]
        """Where stage ``index``'s field ``path`` is written. A templated stage's field is
        placed in the task file: under the template parameter that wrote it (its value,
        ``template.params.target``), else at the template call; the path names the stage
        field and the template line (``... (stages[4].target in templates/x.yaml.j2:70)``)."""
        for site in reversed(self.template_sites):
            if index >= site.start:
                return site.locate_in_task(self.task_yaml, index, path)
        return self.expanded_location(index, *path)

    def expanded_location(self, index: int, *path: str | int):  # type: ignore[no-untyped-def]
        """Where stage ``index``'s field is written, in the template for templated stages."""
        for start, yaml in reversed(self.stage_segments):
            if index >= start:
                return yaml.location((index - start, *path))
        return self.stages_yaml.location((*self.stages_prefix, index, *path))

    def scene_location(self, *path: str | int):  # type: ignore[no-untyped-def]
        return self.scene_yaml.location((*self.scene_prefix, *path))


@dataclass
class TemplateSite:
    """One template call of a task file and the stages it expanded to."""

    start: int  #: index of its first stage in the task
    where: tuple[str | int, ...]  #: YAML path of the call (``("template",)``, ...)
    call: TemplateCall
    expansion: LoadedYaml

    def locate_in_task(
        self, task_yaml: LoadedYaml, index: int, path: tuple[str | int, ...]
    ) -> SourceLocation:
        from costream_compiler.errors import format_yaml_path
        from costream_compiler.templates import params_on_line, template_info

        loc = self.expansion.location((index - self.start, *path))
        stage = format_yaml_path(("stages", index, *path))
        tline = f"{template_info(self.call.name).source_name}:{loc.line}"
        given = [
            n
            for n in (params_on_line(self.call.name, loc.line) if loc.line else [])
            if n in self.call.params
        ]
        if given:
            # of the parameters on that line, the one whose value the field holds
            value = self._value((index - self.start, *path))
            name = next((n for n in given if self.call.params[n] == value), given[0])
            at = task_yaml.location((*self.where, "params", name))
            label = format_yaml_path((*self.where, "params", name))
            return replace(at, yaml_path=f"{label} ({stage} in {tline})")
        return replace(task_yaml.location(self.where), yaml_path=f"{stage} in {tline}")

    def _value(self, path: tuple[str | int, ...]) -> object:
        """The expansion's value at ``path`` (None where there is none)."""
        cur: object = self.expansion.data
        for part in path:
            in_map = isinstance(cur, dict) and part in cur
            in_list = isinstance(cur, list) and isinstance(part, int) and 0 <= part < len(cur)
            if not (in_map or in_list):
                return None
            cur = cur[part]  # type: ignore[index]
        return cur


def _sha(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def load_task(path: Path) -> LoadedTask:
    """Load, validate and cross-check a task file. Raises InputError (exit code 2)."""
    path = Path(path)
    display = str(path)
    text = read_text_checked(path, display, "task file")
    return load_task_yaml(path, text, load_yaml_text(text, display))


def load_task_yaml(path: Path, text: str, task_yaml: LoadedYaml) -> LoadedTask:
    """:func:`load_task` on a task file already parsed (``text`` is its source)."""
    path = Path(path)
    if not isinstance(task_yaml.data, dict):
        raise InputError(
            Diagnostic("a task file must be a YAML mapping", task_yaml.location(()), code="schema")
        )
    tf = validate_model(TaskFile, task_yaml)
    sources = {path.name: _sha(text)}

    # --- scene: inline or a file in the task's folder ---------------------------------
    if isinstance(tf.scene, str):
        from costream_plan.safe_io import SafeIOError, resolve_path, special_file_kind

        task_dir = path.resolve().parent
        try:  # a symlink loop or a bad name: the input's fault, located (issue #35)
            scene_path = resolve_path(task_dir / tf.scene, what="scene path")
        except SafeIOError as e:
            raise InputError(
                Diagnostic(e.message, task_yaml.location(("scene",)), code=e.code)
            ) from None
        if not scene_path.is_relative_to(task_dir):
            raise InputError(
                Diagnostic(
                    f"scene path '{tf.scene}' leaves the task's folder {task_dir}",
                    task_yaml.location(("scene",)),
                    expected="a path inside the task's folder",
                    code="path-escape",
                )
            )
        scene_display = str(path.parent / tf.scene)
        if not scene_path.exists():  # special files: the safe reader says what they are
            raise InputError(
                Diagnostic(
                    f"scene file '{tf.scene}' not found",
                    task_yaml.location(("scene",)),
                    code="missing-file",
                )
            )
        kind = special_file_kind(scene_path)
        if kind is not None:  # a FIFO or a folder: said at the task's `scene:` line (#35)
            raise InputError(
                Diagnostic(
                    f"scene file '{tf.scene}' is {kind}, expected a regular file",
                    task_yaml.location(("scene",)),
                    code="not-regular",
                )
            )
        scene_yaml = load_yaml_file(scene_path, scene_display, "scene file")
        scene = validate_model(Scene, scene_yaml)
        sources[str(scene_path.relative_to(task_dir))] = file_sha256(scene_path)
        scene_prefix: tuple[str | int, ...] = ()
    else:
        scene_yaml, scene_prefix, scene = task_yaml, ("scene",), tf.scene

    # --- stages: written out or expanded from one template or a list of them -----------
    segments: list[tuple[int, LoadedYaml]] = []
    if tf.template is not None:
        from costream_compiler.templates import expand_template

        many = isinstance(tf.template, list)
        calls = tf.template if isinstance(tf.template, list) else [tf.template]
        stages = []
        sites: list[TemplateSite] = []
        for j, call in enumerate(calls):
            where = ("template", j) if many else ("template",)

            def locate_param(name: str, at_key: bool, _w=where):  # type: ignore[no-untyped-def]
                sub = ("params", name) if name else ("params",)  # "": the params mapping
                return task_yaml.location((*_w, *sub), at_key=at_key)

            expanded, template_sources = expand_template(
                call, scene, task_yaml.location(where), locate_param, platform=tf.platform
            )
            sources.update(template_sources)
            part = validate_model(_StageList, expanded, ()).root
            prefix = call.prefix or (str(call.params.get("object")) if many else None)
            if many and not call.params.get("object") and call.prefix is None:
                raise InputError(
                    Diagnostic(
                        f"template '{call.name}' in a list of templates needs a 'prefix' for "
                        "its stage names (it has no 'object' parameter to take one from)",
                        task_yaml.location(where),
                        code="schema",
                    )
                )
            if prefix:
                part = [st.model_copy(update={"name": f"{prefix}_{st.name}"}) for st in part]
            segments.append((len(stages), expanded))
            sites.append(TemplateSite(len(stages), where, call, expanded))
            stages += part
        stages_yaml, stages_prefix = segments[0][1], ()
    else:
        stages_yaml, stages_prefix = task_yaml, ("stages",)
        stages = tf.stages or []
        sites = []
    task = ResolvedTask(
        instruction=tf.instruction, platform=tf.platform, scene=scene, stages=stages, lint=tf.lint
    )
    loaded = LoadedTask(
        task,
        path,
        task_yaml,
        scene_yaml,
        scene_prefix,
        stages_yaml,
        stages_prefix,
        sources,
        segments if len(segments) > 1 else [],
        sites,
    )
    diags = cross_check(loaded)
    if diags:
        raise InputError(diags)
    return loaded


def cross_check(lt: LoadedTask) -> list[Diagnostic]:
    """References and names the schema alone cannot check."""
    scene, diags = lt.task.scene, []
    seen: dict[str, int] = {}
    for i, o in enumerate(scene.objects):
        if o.id in seen:
            diags.append(
                Diagnostic(
                    f"duplicate object id '{o.id}' (first at objects[{seen[o.id]}])",
                    lt.scene_location("objects", i, "id"),
                    code="duplicate",
                )
            )
        seen[o.id] = i
    for i, f in enumerate(scene.frames):
        if f.id in seen or f.id in ("world", "tcp"):
            diags.append(
                Diagnostic(
                    f"frame id '{f.id}' is already used",
                    lt.scene_location("frames", i, "id"),
                    code="duplicate",
                )
            )
        seen[f.id] = i
    res = FrameResolver(scene)
    for i, f in enumerate(scene.frames):
        d = res.check(f.parent, lt.scene_location("frames", i, "parent"))
        if d:
            diags.append(d)
    cyc = res.find_cycle() if not diags else None
    if cyc:
        i = [f.id for f in scene.frames].index(cyc[0])
        diags.append(
            Diagnostic(
                "frame cycle: " + " -> ".join(cyc),
                lt.scene_location("frames", i, "parent"),
                code="frame-cycle",
            )
        )
    for i, p in enumerate(scene.predicates):
        for j, a in enumerate(p.args):
            if a not in res.objects and a not in res.frames and a != "robot":
                diags.append(
                    Diagnostic(
                        f"predicate argument '{a}' is not an object",
                        lt.scene_location("predicates", i, "args", j),
                        choices=sorted(res.objects),
                        code="unknown-ref",
                        given=a,
                    )
                )
    if scene.robot.held_object and scene.robot.held_object not in res.objects:
        diags.append(
            Diagnostic(
                f"held object '{scene.robot.held_object}' is not in the scene",
                lt.scene_location("robot", "held_object"),
                choices=sorted(res.objects),
                code="unknown-ref",
                given=scene.robot.held_object,
            )
        )
    names: dict[str, int] = {}
    for k, st in enumerate(lt.task.stages):
        if st.name in names:
            diags.append(
                Diagnostic(
                    f"duplicate stage name '{st.name}' (first at stages[{names[st.name]}])",
                    lt.stage_location(k, "name"),
                    code="duplicate",
                )
            )
        names[st.name] = k
        refs: list[tuple[str, tuple[str | int, ...], bool]] = []
        if st.target is not None:  # type: ignore[attr-defined]
            refs.append((st.target, ("target",), False))  # type: ignore[attr-defined]
        if st.frames.task_frame:
            refs.append((st.frames.task_frame, ("frames", "task_frame"), False))
        refs.append((st.frames.tool, ("frames", "tool"), True))
        for j, term in enumerate(st.objective.residuals):
            refs.append((term.target, ("objective", "residuals", j, "target"), False))
        for ref, sub, allow_tcp in refs:
            d = res.check(ref, lt.stage_location(k, *sub), allow_tcp=allow_tcp)
            if d:
                diags.append(d)
    return diags
