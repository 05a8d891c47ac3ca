"""Stage templates: ``template: {name, params}`` in a task expands to full stage specs.

A template is ``templates/<name>.yaml.j2``: a jinja2 file whose header is a jinja comment
holding YAML that documents it (``description``, ``params``)::

    {#
    description: Pick an object, insert it into a bore or slot.
    params:
      object: {type: object, doc: the part to pick}
      depth_m: {type: length_m, default: 0.02, doc: insertion depth past the mouth}
    #}

Parameter types are a fixed vocabulary (:data:`ParamType`): object ids, grasp, affordance
and frame references (checked against the scene), lengths in metres, profile IDs and
symbolic levels. There is no numeric type other than geometry, so a template cannot take
gains or thresholds (those stay in the platform calibration).

Rendering uses a :class:`jinja2.sandbox.SandboxedEnvironment` with ``StrictUndefined`` and
a loader confined to ``templates/``. Before compiling a template every source line gets a
trailing YAML comment ``#@@L<n>``; after rendering, each output line's marker says which
template line produced it (loops repeat it, conditionals drop it). The markers are
stripped, the YAML is parsed with positions, and every position is mapped back to the
template line, so a schema error in an expansion names the template line and, through the
file name ``templates/<name>.yaml.j2 (expanded from task.yaml:12:3)``, the task line that
invoked it.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal, get_args

from costream_compiler.data import data_dir
from costream_compiler.errors import Diagnostic, InputError, SourceLocation
from costream_compiler.ref_suggest import suggest_param, suggest_ref
from costream_compiler.schema.common import ControllerProfileId, GuardProfileId, SpeedLevel
from costream_compiler.schema.scene import Scene
from costream_compiler.schema.stage import RecoveryAction
from costream_compiler.schema.task import TemplateCall
from costream_compiler.yaml_loader import LoadedYaml, load_yaml_text

TEMPLATES_DIR = data_dir("templates")
TEMPLATE_SUFFIX = ".yaml.j2"

ParamType = Literal[
    "object",
    "grasp",
    "affordance",
    "frame",
    "length_m",
    "region_m",
    "controller_profile",
    "guard_profile",
    "speed",
    "residual_bounds",
    "search",
    "recovery_action",
]
_CHOICES: dict[str, tuple[str, ...]] = {
    "controller_profile": get_args(ControllerProfileId),
    "guard_profile": get_args(GuardProfileId),
    "speed": get_args(SpeedLevel),
    "residual_bounds": ("none", "tight", "medium", "loose"),
    "search": ("auto", "none", "spiral", "wiggle", "contact_spiral"),
    "recovery_action": get_args(RecoveryAction),
}
_HEADER = re.compile(r"\A\s*\{#(.*?)#\}", re.DOTALL)
_MARK = re.compile(r"\s*#@@L(\d+)$")


@dataclass(frozen=True)
class TemplateParam:
    """One documented template parameter."""

    name: str
    type: ParamType
    doc: str = ""
    required: bool = True
    default: Any = None


@dataclass(frozen=True)
class TemplateInfo:
    """A stage template's header: what it does and the parameters it takes."""

    name: str
    path: Path
    description: str
    params: dict[str, TemplateParam] = field(default_factory=dict)

    @property
    def source_name(self) -> str:
        return f"templates/{self.path.name}"


def available_templates() -> list[str]:
    """Names of the stage templates in ``templates/`` (not the LLM prompt)."""
    return sorted(
        p.name.removesuffix(TEMPLATE_SUFFIX) for p in TEMPLATES_DIR.glob(f"*{TEMPLATE_SUFFIX}")
    )


def template_info(name: str) -> TemplateInfo:
    """Parse the header of ``templates/<name>.yaml.j2``. Raises KeyError if there is none."""
    if name not in available_templates():
        raise KeyError(name)
    path = TEMPLATES_DIR / f"{name}{TEMPLATE_SUFFIX}"
    return _parse_info(name, path, path.read_text(encoding="utf-8"))


@lru_cache(maxsize=64)
def _parse_info(name: str, path: Path, text: str) -> TemplateInfo:
    import yaml

    m = _HEADER.match(text)
    if not m:
        raise ValueError(f"{path}: template has no '{{# ... #}}' header documenting its params")
    head = yaml.safe_load(m.group(1)) or {}
    params = {}
    for pname, spec in (head.get("params") or {}).items():
        extra = set(spec) - {"type", "doc", "default"}
        if extra:
            raise ValueError(
                f"{path}: param '{pname}' has unknown keys {sorted(extra)} "
                "(quote docs that contain commas)"
            )
        if spec["type"] not in get_args(ParamType):
            raise ValueError(f"{path}: param '{pname}' has unknown type '{spec['type']}'")
        params[pname] = TemplateParam(
            pname, spec["type"], spec.get("doc", ""), "default" not in spec, spec.get("default")
        )
    return TemplateInfo(name, path, str(head.get("description", "")).strip(), params)


def _is_length(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and 0 <= v < 10


def _check_param(p: TemplateParam, value: Any, scene: Scene) -> str | None:
    """Why ``value`` is not a valid ``p``, or None."""
    bad = _param_problem(p, value, scene)
    return bad[0] if bad else None


def _param_problem(
    p: TemplateParam, value: Any, scene: Scene
) -> tuple[str, list[str], str | None] | None:
    """(why, valid choices, the part as given) when ``value`` is not a valid ``p``."""
    why = _check_param_value(p, value, scene)
    if why is None:
        return None
    if p.type in ("grasp", "affordance", "frame") and isinstance(value, str):
        obj_id, _, part = value.partition(".")
        obj = next((o for o in scene.objects if o.id == obj_id), None)
        if obj is not None and part:
            kinds = {"grasp": obj.grasps, "affordance": obj.affordances}.get(
                p.type, [*obj.grasps, *obj.affordances]
            )
            return why, [f"{obj_id}.{k.id}" for k in kinds], value
        return why, sorted(o.id for o in scene.objects), obj_id
    if p.type in _CHOICES and isinstance(value, str):
        return why, list(_CHOICES[p.type]), value
    return why, [], None


def _check_param_value(p: TemplateParam, value: Any, scene: Scene) -> str | None:
    objects = {o.id: o for o in scene.objects}
    if p.type == "length_m":
        return (
            None
            if _is_length(value)
            else (f"expected a length in metres (0 <= x < 10), got {value!r}")
        )
    if p.type == "region_m":
        ok = (
            isinstance(value, list)
            and len(value) == 2
            and all(_is_length(v) and v > 0 for v in value)
        )
        return None if ok else f"expected [x, y] in metres (each > 0), got {value!r}"
    if not isinstance(value, str):
        return f"expected a string, got {value!r}"
    if p.type in _CHOICES:
        return (
            None
            if value in _CHOICES[p.type]
            else (f"invalid {p.type} '{value}'; valid: {', '.join(_CHOICES[p.type])}")
        )
    obj_id, _, part = value.partition(".")
    if p.type == "frame" and value == "tcp":
        return None
    if p.type == "object":
        return (
            None if value in objects else (f"unknown object '{value}'; valid: {', '.join(objects)}")
        )
    if obj_id not in objects:
        if p.type == "frame" and (
            (not part and value in {f.id for f in scene.frames}) or value == "world"
        ):
            return None
        return f"'{value}' names unknown object '{obj_id}'; valid: {', '.join(objects)}"
    obj = objects[obj_id]
    kinds = {
        "grasp": obj.grasps,
        "affordance": obj.affordances,
        "frame": [*obj.grasps, *obj.affordances],
    }[p.type]
    if p.type == "frame" and not part:
        return None
    names = [k.id for k in kinds]
    if part not in names:
        return f"object '{obj_id}' has no {p.type} '{part}'; valid: " + (
            ", ".join(f"{obj_id}.{n}" for n in names) or "none"
        )
    return None


ParamLocator = Callable[[str, bool], SourceLocation]


def resolve_params(
    call: TemplateCall, scene: Scene, where: SourceLocation, locate: ParamLocator | None = None
) -> dict[str, Any]:
    """Check ``call`` against its template's header; the params with defaults filled in.

    ``locate(name, at_key)`` places an error under the parameter's key (an unknown name)
    or its value (a bad value); without it every error is placed at ``where``."""

    def at(name: str | None, at_key: bool = False) -> SourceLocation:
        return where if locate is None or name is None else locate(name, at_key)

    names = available_templates()
    if call.name not in names:
        raise InputError(
            Diagnostic(
                f"unknown stage template '{call.name}'",
                where,
                choices=names,
                code="unknown-template",
                given=call.name,
            )
        )
    info = template_info(call.name)
    diags = []
    unknown = sorted(set(call.params) - set(info.params))
    for u in unknown:
        diags.append(
            Diagnostic(
                f"template '{call.name}' has no parameter '{u}'",
                at(u, True),
                choices=sorted(info.params),
                code="template-param",
                given=u,
                suggested=suggest_param(u, info.params),
            )
        )
    missing = [n for n, p in info.params.items() if p.required and n not in call.params]
    if missing:
        diags.append(
            Diagnostic(
                f"template '{call.name}' needs parameter(s) {', '.join(missing)}",
                at("" if call.params else None, True),
                expected=", ".join(
                    f"{n} ({info.params[n].type}"
                    + (f": {info.params[n].doc})" if info.params[n].doc else ")")
                    for n in missing
                ),
                choices=sorted(info.params),
                code="template-param",
            )
        )
    values = {n: p.default for n, p in info.params.items() if not p.required}
    for n, v in call.params.items():
        if n in info.params:
            bad = _param_problem(info.params[n], v, scene)
            if bad:
                why, choices, given = bad
                diags.append(
                    Diagnostic(
                        f"template parameter '{n}': {why}",
                        at(n),
                        code="template-param",
                        given=given,
                        suggested=suggest_ref(v, choices, scene, info.params[n].doc)
                        if choices
                        else None,
                    )
                )
            values[n] = v
    if diags:
        raise InputError(diags)
    return values


def _environment():  # type: ignore[no-untyped-def]
    from jinja2 import FileSystemLoader, StrictUndefined
    from jinja2.sandbox import SandboxedEnvironment

    class _MarkingLoader(FileSystemLoader):
        """Confined to ``templates/``; tags every source line with its line number."""

        def get_source(self, environment, template):  # type: ignore[no-untyped-def]
            src, filename, uptodate = super().get_source(environment, template)
            marked = "\n".join(f"{ln} #@@L{i}" for i, ln in enumerate(src.split("\n"), 1))
            return marked, filename, uptodate

    return SandboxedEnvironment(
        loader=_MarkingLoader(str(TEMPLATES_DIR)),
        undefined=StrictUndefined,
        autoescape=False,
        keep_trailing_newline=True,
    )


def _scene_helpers(scene: Scene, platform: str | None = None) -> dict[str, Any]:
    objects = {o.id: o for o in scene.objects}

    def insertion_search(tool: str, target: str) -> str:
        """The search an insertion of ``tool`` into ``target`` needs, from the cavity's
        capture range and the anchor's uncertainty (insertion_strategy.py)."""
        from costream_compiler.insertion_strategy import choose_search

        return "none" if platform is None else choose_search(tool, target, scene, platform)

    def grounding_of(ref: str) -> str:
        """The geometry source kind of the object a reference belongs to."""
        obj = objects.get(ref.partition(".")[0])
        return obj.geometry_source.kind if obj else "calibrated_fixture"

    def object_of(ref: str) -> str:
        return ref.partition(".")[0]

    return {
        "grounding_of": grounding_of,
        "object_of": object_of,
        "object_ids": sorted(objects),
        "insertion_search": insertion_search,
    }


def render_template(
    name: str, values: dict[str, Any], scene: Scene, platform: str | None = None
) -> list[tuple[str, int]]:
    """Render a template; each output line with the template line it came from."""
    from jinja2 import TemplateError

    try:
        text = (
            _environment()
            .get_template(f"{name}{TEMPLATE_SUFFIX}")
            .render(**values, **_scene_helpers(scene, platform))
        )
    except TemplateError as e:
        raise InputError(
            Diagnostic(
                f"template '{name}' failed to render: {e}",
                SourceLocation(f"templates/{name}{TEMPLATE_SUFFIX}", getattr(e, "lineno", None)),
                code="template-render",
            )
        ) from None
    out: list[tuple[str, int]] = []
    last = 1
    for ln in text.split("\n"):
        m = _MARK.search(ln)
        if m:
            last = int(m.group(1))
            ln = ln[: m.start()]
        out.append((ln, last))
    return out


def _remap(diag: Diagnostic, line_map: list[int]) -> Diagnostic:
    loc = diag.location
    if loc is None or loc.line is None or not 1 <= loc.line <= len(line_map):
        return diag
    diag.location = SourceLocation(loc.file, line_map[loc.line - 1], loc.column, loc.yaml_path)
    # (no source line: the expanded text's line is not the template's)
    return diag


def params_on_line(name: str, line: int) -> tuple[str, ...]:
    """The parameters of template ``name`` that its source line ``line`` uses (in a
    ``{{ ... }}`` or ``{% ... %}``), in the order written: which of the user's values put
    there what an error on that line is about."""
    info = template_info(name)
    return _params_on_line(info.path, tuple(info.params), line)


@lru_cache(maxsize=4096)
def _params_on_line(path: Path, params: tuple[str, ...], line: int) -> tuple[str, ...]:
    lines = path.read_text(encoding="utf-8").split("\n")
    if not 1 <= line <= len(lines):
        return ()
    out: list[str] = []
    for expr in re.findall(r"\{\{(.*?)\}\}|\{%(.*?)%\}", lines[line - 1]):
        for word in re.findall(r"[A-Za-z_][A-Za-z0-9_]*", " ".join(expr)):
            if word in params and word not in out:
                out.append(word)
    return tuple(out)


def expand_template(
    call: TemplateCall,
    scene: Scene,
    where: SourceLocation,
    locate: ParamLocator | None = None,
    platform: str | None = None,
) -> tuple[LoadedYaml, dict[str, str]]:
    """Expand ``call`` into a list of stage mappings with template-line positions.

    Returns the parsed expansion (a :class:`LoadedYaml` whose ``file`` names the template
    and the task line that invoked it) and ``{"templates/<name>.yaml.j2": sha256}``.
    Raises :class:`InputError` located at ``where`` for unknown templates or bad params.
    """
    values = resolve_params(call, scene, where, locate)
    info = template_info(call.name)
    lines = render_template(call.name, values, scene, platform)
    line_map = [n for _, n in lines]
    display = f"{info.source_name} (expanded from {where})"
    try:
        loaded = load_yaml_text("\n".join(t for t, _ in lines), display)
    except InputError as e:
        raise InputError([_remap(d, line_map) for d in e.diagnostics]) from None
    loaded.remap_lines(line_map)
    if not isinstance(loaded.data, list):
        raise InputError(
            Diagnostic(
                f"template '{call.name}' must expand to a list of stages",
                SourceLocation(display, 1, 1),
                code="template-render",
            )
        )
    sha = hashlib.sha256(info.path.read_bytes()).hexdigest()
    return loaded, {info.source_name: sha}
