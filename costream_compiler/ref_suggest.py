"""Did-you-mean for a frame reference that names nothing: by what the name means first,
then by its spelling.

``fixture.hole`` where ``fixture`` has a ``bore`` affordance called ``bore`` and a
``handle`` one called ``handle``: by spelling alone ``handle`` is nearer (difflib 0.6 vs
0.5), but a hole is a bore. So the words of the name (split at ``_``, ``-``) are read as
affordance types — a type itself (``bore``) or a common word for one (:data:`TYPE_WORDS`)
— and an affordance of that type is the suggestion. Failing that, the types a template
parameter's documentation names ("the bore or slot to insert into") narrow the choices;
failing that, the closest spelling (:func:`~costream_compiler.errors.suggest`).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

from costream_compiler.errors import suggest

#: Everyday words for affordance types (scene schema ``AffordanceType``), most likely first.
TYPE_WORDS: dict[str, tuple[str, ...]] = {
    "hole": ("bore", "slot", "socket"),
    "opening": ("bore", "slot", "socket"),
    "hollow": ("bore", "socket"),
    "cavity": ("socket", "bore", "slot"),
    "pocket": ("socket", "slot"),
    "recess": ("socket", "bore"),
    "groove": ("slot",),
    "channel": ("slot",),
    "port": ("socket", "bore", "slot"),
    "receptacle": ("socket", "bore"),
    "key": ("button",),
    "switch": ("button",),
    "pushbutton": ("button",),
    "point": ("tip",),
    "end": ("tip",),
    "nose": ("tip",),
    "rod": ("shaft",),
    "pin": ("shaft", "tip"),
    "axle": ("shaft",),
    "grip": ("handle",),
    "knob": ("handle",),
    "lever": ("handle",),
    "face": ("surface",),
    "top": ("surface",),
    "side": ("edge", "surface"),
    "rim": ("edge",),
    "lip": ("edge",),
}


def _types_meant(name: str, known: set[str]) -> list[str]:
    out: list[str] = []
    for word in re.split(r"[_\-\s.]+", name.lower()):
        for t in (word,) if word in known else TYPE_WORDS.get(word, ()):
            if t not in out:
                out.append(t)
    return out


def suggest_part(part: str, parts: Sequence[Any], doc: str = "") -> str | None:
    """The id among ``parts`` (grasps and affordances, with ``.id`` and maybe ``.type``)
    that ``part`` was probably meant as, or None."""
    ids = [p.id for p in parts]
    if not part or part in ids:
        return None
    typed = [(p.id, getattr(p, "type", None)) for p in parts]
    known = {t for _, t in typed if t}
    for t in _types_meant(part, known | set(TYPE_WORDS_ALL)):
        hit = next((i for i, pt in typed if pt == t), None)
        if hit is not None:
            return hit
    spelt = suggest(part, ids)
    if doc:
        wanted = [t for t in sorted(known) if re.search(rf"\b{t}s?\b", doc.lower())]
        fits = [i for i, pt in typed if pt in wanted]
        if fits and spelt not in fits:
            return suggest(part, fits) or (fits[0] if len(fits) == 1 else None)
    return spelt


def suggest_ref(ref: Any, choices: Sequence[str], scene: Any, doc: str = "") -> str | None:
    """For a reference ``object.part`` that names nothing: the full reference probably
    meant (``fixture.bore`` for ``fixture.hole``), else the closest of ``choices``."""
    if not isinstance(ref, str):
        return None
    obj_id, _, part = ref.partition(".")
    obj = next((o for o in scene.objects if o.id == obj_id), None)
    if obj is None or not part:
        return suggest(obj_id, choices) if obj is None else suggest(ref, choices)
    pool = [p for p in [*obj.grasps, *obj.affordances] if f"{obj_id}.{p.id}" in choices]
    hit = suggest_part(part, pool, doc)
    return f"{obj_id}.{hit}" if hit else None


def _affordance_types() -> tuple[str, ...]:
    from typing import get_args

    from costream_compiler.schema.scene import AffordanceType

    return get_args(AffordanceType)


TYPE_WORDS_ALL: tuple[str, ...] = _affordance_types()


def suggest_param(name: str, params: dict[str, Any]) -> str | None:
    """For an unknown template parameter: the parameter whose documentation names the
    affordance type ``name`` means (``hole`` -> the one documented as "the bore or slot"),
    else the closest spelling."""
    for t in _types_meant(name, set(TYPE_WORDS_ALL)):
        hits = [n for n, p in params.items() if re.search(rf"\b{t}s?\b", p.doc.lower())]
        if len(hits) == 1:
            return hits[0]
    return suggest(name, list(params))
