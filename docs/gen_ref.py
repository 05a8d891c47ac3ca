"""The generated reference pages of the documentation site, and the mkdocs hook that adds them.

Every page here is made from the project's own sources when the site is built, so it cannot
go stale: the task-file and scene-file references from the JSON Schemas of the pydantic
models (``costream_compiler.json_schemas``, the same text as ``specs/*.schema.json``), the
template reference from the ``{# params: ... #}`` headers of ``templates/*.yaml.j2``, the CLI
reference from the typer app, and the lint rules from their registry
(``costream_compiler.lint.rules.RULES``). ``mkdocs.yml`` names this file under ``hooks:``;
``tests/test_docs.py`` runs :func:`generated_pages` and builds the site.

Run it alone to print one page: ``python docs/gen_ref.py reference/task.md``.
"""

from __future__ import annotations

import html
import json
import re
import sys
from typing import Any

#: pages the site's nav names that other work writes (trust.md, robot.md, draft.md, ...):
#: until a checkout has one, the build shows a short placeholder instead of failing
#: (`mkdocs build --strict` refuses a nav entry without its file)


def _cell(text: Any) -> str:
    """One table cell: a single line, pipes escaped."""
    return _prose(" ".join(str(text).split()).replace("|", "\\|"))


def _prose(text: str) -> str:
    """``<object>.<grasp>`` outside code would be read as HTML tags: escaped."""
    parts = re.split(r"(`[^`]*`)", text)
    return "".join(
        q if q.startswith("`") else q.replace("<", "&lt;").replace(">", "&gt;") for q in parts
    )


def _slug(name: str) -> str:
    """The anchor mkdocs' toc gives a heading ``name`` (lower case, no punctuation)."""
    return re.sub(r"[^a-z0-9_-]", "", name.lower().replace(" ", "-"))


# ---------------------------------------------------------------------------------------
# JSON Schema -> tables


class _SchemaDoc:
    """Renders one JSON Schema's definitions as sections of field tables."""

    def __init__(self, schema: dict[str, Any], elsewhere: dict[str, str]):
        self.schema = schema
        self.defs: dict[str, Any] = schema.get("$defs", {})
        self.elsewhere = elsewhere  # definition name -> page that documents it

    def link(self, name: str) -> str:
        page = self.elsewhere.get(name, "")
        return f"[`{name}`]({page}#{_slug(name)})"

    def type_of(self, p: dict[str, Any]) -> str:
        if "$ref" in p:
            return self.link(p["$ref"].rsplit("/", 1)[-1])
        if "const" in p:
            return f"`{json.dumps(p['const'])}`"
        if "enum" in p:
            return "one of " + ", ".join(f"`{json.dumps(v)}`" for v in p["enum"])
        for key in ("anyOf", "oneOf"):
            if key in p:  # an optional field's `null` is said by its default, not here
                parts = [self.type_of(q) for q in p[key] if q.get("type") != "null"]
                return " or ".join(dict.fromkeys(parts)) or "null"
        t = p.get("type")
        if t == "array":
            items = p.get("items")
            if isinstance(items, dict) and items:
                inner = self.type_of(items)
            elif "prefixItems" in p:
                inner = ", ".join(self.type_of(q) for q in p["prefixItems"])
                return f"[{inner}]"
            else:
                inner = "any"
            n = [p.get("minItems"), p.get("maxItems")]
            size = f" ({n[0]})" if n[0] is not None and n[0] == n[1] else ""
            return f"list{size} of {inner}"
        if t == "object":
            extra = p.get("additionalProperties")
            if isinstance(extra, dict) and extra:
                return f"map of name to {self.type_of(extra)}"
            return "mapping"
        if t == "null":
            return "null"
        if isinstance(t, list):
            return " or ".join(t)
        return str(t) if t else "any"

    @staticmethod
    def bounds(p: dict[str, Any]) -> str:
        parts = []
        for key, sym in (
            ("minimum", "≥"),
            ("exclusiveMinimum", ">"),
            ("maximum", "≤"),
            ("exclusiveMaximum", "<"),
        ):
            if key in p:
                parts.append(
                    f"{sym} {p[key]:g}" if isinstance(p[key], float) else f"{sym} {p[key]}"
                )
        for key, word in (("minLength", "length ≥"), ("maxLength", "length ≤")):
            if key in p:
                parts.append(f"{word} {p[key]}")
        for q in p.get("anyOf", []):
            b = _SchemaDoc.bounds(q)
            if b:
                parts.append(b)
        if p.get("type") == "array" and isinstance(p.get("items"), dict):
            b = _SchemaDoc.bounds(p["items"])
            if b:
                parts.append("each " + b)
        return ", ".join(dict.fromkeys(parts))

    def table(self, d: dict[str, Any]) -> list[str]:
        props = d.get("properties") or {}
        if not props:
            return []
        required = set(d.get("required", []))
        rows = ["| field | type | required / default | description |", "|---|---|---|---|"]
        for name, p in props.items():
            if name in required:
                need = "**required**"
            elif "default" in p:
                need = f"default `{json.dumps(p['default'])}`"
            else:
                need = "optional"
            desc = p.get("description", "")
            b = self.bounds(p)
            if b:
                desc = f"{desc} ({b})" if desc else b
            rows.append(f"| `{name}` | {_cell(self.type_of(p))} | {need} | {_cell(desc)} |")
        return rows

    @staticmethod
    def _signature(d: dict[str, Any]) -> tuple:
        props = d.get("properties") or {}
        return tuple(
            (
                n,
                json.dumps(
                    {k: v for k, v in p.items() if k not in ("const", "default")}, sort_keys=True
                ),
            )
            for n, p in props.items()
        )

    def section(self, name: str, d: dict[str, Any], level: str, seen: dict) -> list[str]:
        out = [f"{level} `{name}`" if level else "", ""]
        if d.get("description"):
            out += [_prose(d["description"].strip()), ""]
        sig = self._signature(d)
        if d.get("properties") and sig in seen:
            consts = [
                f"`{n}: {json.dumps(p['const'])}`"
                for n, p in d["properties"].items()
                if "const" in p
            ]
            out += [
                f"The same fields as {self.link(seen[sig])}"
                + (f", with {', '.join(consts)}." if consts else "."),
                "",
            ]
            return out
        if d.get("properties"):
            seen[sig] = name
        if "enum" in d:
            out += ["One of " + ", ".join(f"`{json.dumps(v)}`" for v in d["enum"]) + ".", ""]
        elif not d.get("properties") and ("anyOf" in d or "oneOf" in d or "type" in d):
            out += [f"A {self.type_of(d)}.", ""]
        out += self.table(d)
        return [*out, ""]

    def render(self, title: str, intro: str, skip: set[str]) -> str:
        seen: dict = {}
        lines = [f"# {title}", "", intro, "", "## The file", ""]
        lines += self.section("", self.schema, "", seen)[2:]
        lines += ["## Definitions", ""]
        for name in sorted(self.defs):
            if name in skip:
                continue
            lines += self.section(name, self.defs[name], "###", seen)
        return "\n".join(lines).rstrip() + "\n"


def schema_pages() -> dict[str, str]:
    from costream_compiler.json_schemas import schema_dict

    scene, task = schema_dict("scene"), schema_dict("task")
    scene_defs = set(scene.get("$defs", {}))
    on_scene = {n: "scene.md" for n in scene_defs}
    scene_page = _SchemaDoc(scene, {}).render(
        "Scene file reference",
        "Generated from `specs/scene.schema.json` (`costream schema scene`), the JSON Schema "
        "of the Scene Summary's pydantic model `costream_compiler/schema/scene.py`. A scene "
        "file is the `scene:` of a task, inline or as a path next to the task file. Poses "
        "are in metres and degrees or `wxyz` quaternions (see [Conventions](../conventions.md)).",
        skip=set(),
    )
    task_page = _SchemaDoc(task, on_scene).render(
        "Task file reference",
        "Generated from `specs/task.schema.json` (`costream schema task`), the JSON Schema "
        "of `costream_compiler/schema/task.py` and `stage.py`. The scene's types are on the "
        "[scene file reference](scene.md). A stage's `kind` selects its table; the kinds "
        "differ in their motion templates and in whether they name a `target`. A task "
        "file never carries gains, thresholds or speeds: the profile names it gives "
        "resolve to the platform calibration's numbers "
        "(`costream profiles`).",
        skip=scene_defs,
    )
    return {"reference/scene.md": scene_page, "reference/task.md": task_page}


# ---------------------------------------------------------------------------------------
# templates


def templates_page() -> str:
    from costream_compiler.templates import available_templates, template_info

    names = available_templates()
    lines = [
        "# Template reference",
        "",
        "Generated from the `{# ... #}` header of each `templates/<name>.yaml.j2` "
        "(`costream templates NAME` prints the same). A task "
        "names one or more templates instead of writing its stages "
        "(`template: {name: peg_insertion, params: {...}}`, or a list of them); "
        "`costream compile` checks the parameters against these headers and expands the "
        "template into stages. Parameters without a default are required. Types: `object`, "
        "`grasp` and `affordance` are references into the scene (`<object>`, "
        "`<object>.<grasp>`, `<object>.<affordance>`); `length_m` is metres; the profile "
        "types name a profile of `costream profiles`.",
        "",
        "| template | what it does |",
        "|---|---|",
    ]
    infos = [template_info(n) for n in names]
    for info in infos:
        first = info.description.split(". ")[0].rstrip(".")
        lines.append(f"| [`{info.name}`](#{_slug(info.name)}) | {_cell(first)} |")
    lines.append("")
    for info in infos:
        lines += [
            f"## {info.name}",
            "",
            _prose(info.description),
            "",
            f"Source: `{info.source_name}`.",
            "",
        ]
        lines += ["| parameter | type | default | meaning |", "|---|---|---|---|"]
        for p in info.params.values():
            default = "**required**" if p.required else f"`{json.dumps(p.default)}`"
            lines.append(f"| `{p.name}` | `{p.type}` | {default} | {_cell(p.doc)} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


# ---------------------------------------------------------------------------------------
# CLI


def _param_row(p: Any, ctx: Any) -> str:
    """One option or argument as ``--help`` shows it (its help record)."""
    record = p.get_help_record(ctx)
    if record is None:
        return ""
    name, help_text = record
    kind = "argument" if p.param_type_name == "argument" else "option"
    code = html.escape(" ".join(name.split())).replace("|", "&#124;")  # no cell split
    return f"| <code>{code}</code> | {kind} | {_cell(help_text)} |"


def cli_page() -> str:
    import typer.main

    from costream_compiler.cli import app

    group = typer.main.get_command(app)
    ctx = group.context_class(group, info_name="costream")
    lines = [
        "# CLI reference",
        "",
        "Generated from the `costream` command's typer app (`costream_compiler/cli.py`) when "
        "the site is built; `costream COMMAND --help` prints the same. Exit codes (every "
        "command): **0** ok, **1** the task or run failed (or lint findings), **2** invalid "
        "input or argument (nothing written), **3** internal error.",
        "",
        "| command | what it does |",
        "|---|---|",
    ]
    names = group.list_commands(ctx)
    for n in names:
        cmd = group.get_command(ctx, n)
        lines.append(
            f"| [`costream {n}`](#costream-{_slug(n)}) | "
            f"{_cell(cmd.get_short_help_str(limit=200))} |"
        )
    lines.append("")
    for n in names:
        cmd = group.get_command(ctx, n)
        sub = cmd.context_class(cmd, info_name=n, parent=ctx)
        usage = " ".join(cmd.collect_usage_pieces(sub))
        lines += [f"## costream {n}", "", "```", f"costream {n} {usage}".rstrip(), "```", ""]
        if cmd.help:
            text = cmd.help.split("\f")[0]
            lines += [_prose(text.strip()), ""]
        params = [p for p in cmd.get_params(sub) if p.name != "help"]
        if params:
            lines += ["| name | kind | description |", "|---|---|---|"]
            lines += [r for r in (_param_row(p, sub) for p in params) if r]
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


# ---------------------------------------------------------------------------------------
# lint rules


def lint_rules_page() -> str:
    from costream_compiler.lint.rules import RULES

    lines = [
        "# Lint rules",
        "",
        "Generated from the rule registry (`costream_compiler/lint/rules.py`, `RULES`); "
        "`costream lint --list-rules` lists them and `costream lint --explain ID` prints one. "
        "Rule IDs never change meaning. Select or skip rules with `--select` / `--ignore`, "
        "or in a task file's `lint: {ignore: [...]}`.",
        "",
        "| rule | name | severity | summary |",
        "|---|---|---|---|",
    ]
    for r in RULES.values():
        lines.append(
            f"| [{r.id}](#{_slug(r.id)}) | `{r.name}` | {r.severity} | {_cell(r.summary)} |"
        )
    lines.append("")
    for r in RULES.values():
        lines += [f"## {r.id}", "", f"**{r.name}** ({r.severity}): {r.summary}", ""]
        if r.explanation:
            lines += [_prose(r.explanation.strip()), ""]
    return "\n".join(lines).rstrip() + "\n"


# ---------------------------------------------------------------------------------------


def generated_pages() -> dict[str, str]:
    """Every generated page, by its path in the site (``reference/task.md``, ...)."""
    pages = schema_pages()
    pages["reference/templates.md"] = templates_page()
    pages["reference/cli.md"] = cli_page()
    pages["reference/lint-rules.md"] = lint_rules_page()
    return pages


def _nav_pages(nav: Any, title: str = "") -> list[tuple[str, str]]:
    """(title, path) of every page the nav names."""
    if isinstance(nav, str):
        return [] if "://" in nav else [(title, nav)]
    if isinstance(nav, list):
        return [tp for item in nav for tp in _nav_pages(item, title)]
    if isinstance(nav, dict):
        return [tp for t, item in nav.items() for tp in _nav_pages(item, t)]
    return []


def placeholder(title: str) -> str:
    return f"# {title}\n\nThis page is not written yet in this checkout.\n"


def on_files(files: Any, config: Any) -> Any:
    """mkdocs hook: add the generated pages (and placeholders for pages not yet written)."""
    from mkdocs.structure.files import File

    pages = generated_pages()
    for title, uri in _nav_pages(config.get("nav") or []):
        if uri not in pages and files.get_file_from_path(uri) is None:
            pages[uri] = placeholder(title)
    for uri, text in pages.items():
        old = files.get_file_from_path(uri)
        if old is not None:
            files.remove(old)
        files.append(File.generated(config, uri, content=text))
    return files


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(generated_pages()[sys.argv[1]])
