"""Turn pydantic validation errors into located, human-readable diagnostics.

The one shared helper for schema errors: every model validation of user input goes
through :func:`validate_model` so messages look the same everywhere (DESIGN §6: copy-pasted
checks drift).
"""

from __future__ import annotations

import typing
from typing import Any, Literal, TypeVar, get_args, get_origin

from pydantic import BaseModel, ValidationError

from costream_compiler.errors import Diagnostic, InputError
from costream_compiler.yaml_loader import LoadedYaml, YamlPath

M = TypeVar("M", bound=BaseModel)

_TYPE_NAMES = {
    "float_type": "a number",
    "int_type": "an integer",
    "string_type": "a string",
    "bool_type": "true or false",
    "list_type": "a list",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "model_attributes_type": "a mapping",
    "finite_number": "a finite number (not NaN or infinity)",
}


def _data_path(data: Any, loc: tuple[Any, ...]) -> YamlPath:
    """Map a pydantic ``loc`` to a path in the data, dropping union/tag components."""
    out: list[str | int] = []
    cur = data
    for part in loc:
        if (isinstance(cur, dict) and isinstance(part, str) and part in cur) or (
            isinstance(cur, list) and isinstance(part, int) and 0 <= part < len(cur)
        ):
            out.append(part)
            cur = cur[part]
        elif isinstance(cur, dict) and isinstance(part, str) and part not in cur:
            # a missing field or a union tag: keep it only if it is the last component
            if part == loc[-1]:
                out.append(part)
            continue
    return tuple(out)


def _literal_choices(model: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """Best effort: the allowed values of the Literal field at ``loc``."""
    ann: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        ann = _field_annotation(ann, part)
        if ann is None:
            return []
    return sorted(_literals_in(ann))


def _field_annotation(ann: Any, name: str) -> Any:
    for cand in _flatten(ann):
        if isinstance(cand, type) and issubclass(cand, BaseModel):
            f = cand.model_fields.get(name) or next(
                (f for f in cand.model_fields.values() if f.alias == name), None
            )
            if f is not None:
                return f.annotation
    return None


def _flatten(ann: Any) -> list[Any]:
    origin = get_origin(ann)
    if origin is typing.Annotated:
        return _flatten(get_args(ann)[0])
    if origin in (list, tuple, dict):
        return [a for arg in get_args(ann) for a in _flatten(arg)]
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        return [a for arg in get_args(ann) for a in _flatten(arg)]
    import types

    if isinstance(ann, types.UnionType):
        return [a for arg in get_args(ann) for a in _flatten(arg)]
    return [ann]


def _literals_in(ann: Any) -> set[str]:
    out: set[str] = set()
    for cand in _flatten(ann):
        if get_origin(cand) is Literal:
            out.update(str(v) for v in get_args(cand))
    return out


def diagnostics_from_validation_error(
    err: ValidationError,
    loaded: LoadedYaml,
    model: type[BaseModel] | None = None,
    prefix: YamlPath = (),
) -> list[Diagnostic]:
    diags: list[Diagnostic] = []
    seen: set[tuple[YamlPath, str]] = set()
    errors = err.errors(include_url=False)
    # `scene: Scene | str`: when a mapping was given, the "expected a string" branch is noise.
    pruned = [
        e
        for e in errors
        if not (
            e["type"] == "string_type" and e["loc"] and e["loc"][-1] in ("constrained-str", "str")
        )
    ]
    for e in pruned or errors:
        loc = tuple(e["loc"])
        path = (*prefix, *_data_path(_get(loaded.data, prefix), loc))
        typ = e["type"]
        choices: list[str] = []
        given: str | None = None
        at_key = False
        if typ == "extra_forbidden":
            msg = f"unknown field '{loc[-1]}'"
            given, at_key = str(loc[-1]), True
            parent_loc = loc[:-1]
            if model is not None:
                ann = model
                for part in parent_loc:
                    if isinstance(part, int):
                        continue
                    nxt = _field_annotation(ann, part)
                    if nxt is not None:  # None: a union tag such as 'insert', skip it
                        ann = nxt
                for cand in _flatten(ann):
                    if isinstance(cand, type) and issubclass(cand, BaseModel):
                        choices = sorted(f.alias or n for n, f in cand.model_fields.items())
                        break
        elif typ == "missing":
            msg = f"missing required field '{loc[-1]}'"
        elif typ in ("union_tag_invalid", "union_tag_not_found"):
            ctx = e.get("ctx", {})
            disc = str(ctx.get("discriminator", "")).strip("'")
            path = (*path, disc)
            tags = str(ctx.get("expected_tags", ""))
            choices = [c.strip().strip("'") for c in tags.split(",") if c.strip()]
            given = str(ctx.get("tag")) if typ == "union_tag_invalid" else None
            msg = (
                f"invalid {disc} {ctx.get('tag')!r}"
                if typ == "union_tag_invalid"
                else f"missing required field '{disc}'"
            )
        elif typ == "literal_error":
            value = e.get("input")
            expected = e.get("ctx", {}).get("expected", "")
            msg = f"invalid value {value!r}"
            given = value if isinstance(value, str) else None
            choices = [
                c.strip().strip("'")
                for c in str(expected).replace(" or ", ",").split(",")
                if c.strip()
            ]
            if not choices and model is not None:
                choices = _literal_choices(model, loc)
        elif typ in _TYPE_NAMES or typ.endswith("_type"):
            msg = f"wrong type: got {type(e.get('input')).__name__} {e.get('input')!r}"
            exp = _TYPE_NAMES.get(typ, typ.replace("_type", ""))
            d = Diagnostic(msg, loaded.location(path), expected=exp, code="schema")
            key = (path, d.message)
            if key not in seen:
                seen.add(key)
                diags.append(d)
            continue
        else:
            msg = e["msg"].removeprefix("Value error, ")
        key = (path, msg)
        if key in seen:
            continue
        seen.add(key)
        where = loaded.location(path, at_key=at_key)
        diags.append(Diagnostic(msg, where, choices=choices, code="schema", given=given))
    return diags


def _get(data: Any, prefix: YamlPath) -> Any:
    for p in prefix:
        data = data[p]
    return data


def validate_model(model: type[M], loaded: LoadedYaml, prefix: YamlPath = ()) -> M:
    """Validate ``loaded.data`` (or the part at ``prefix``) against ``model``, located errors."""
    try:
        return model.model_validate(_get(loaded.data, prefix))
    except ValidationError as e:
        raise InputError(diagnostics_from_validation_error(e, loaded, model, prefix)) from None
