"""What `costream compile` refuses, as lint findings: the task is compiled as the compiler
does (seating, grounding, motion, feasibility, reachability), and each located refusal
becomes a finding, so a file that lints clean compiles.

* ``CS116`` the arm cannot take a stage's poses: a TCP pose out of reach (the compiler's IK
  follow-through), or a path over the joint limits or joint speeds (its joint-path check);
* ``CS114`` a scene the compiler refuses (already reported by the scene check);
* ``CS115`` every other refusal (a peg wider than its bore, a motion too long, ...).

A refusal at the place a rule has already reported is dropped by the runner (the rule's
finding says more: it is the same problem).

Templated stages are located by :meth:`~costream_compiler.loader.LoadedTask.stage_location`:
at the template parameter that wrote the field, in the user's file.
"""

from __future__ import annotations

from collections.abc import Iterator

from costream_compiler.errors import Diagnostic, InputError
from costream_compiler.lint.rules import RULES, Finding, LintContext, _check

_SCENE_CODES = {"infeasible", "unbuildable", "not-mesh"}
#: the arm cannot take the stage's poses: out of reach, or over its joint limits or joint
#: speeds along the stage's path (costream_compiler/joint_path.py)
_ARM_CODES = {"unreachable", "joint-path"}


def rule_for(d: Diagnostic, ctx: LintContext) -> str:
    """The lint rule a compiler diagnostic is reported under."""
    if d.code in _ARM_CODES:
        return "CS116"
    loc = d.location
    in_scene = (
        loc is not None
        and loc.file == ctx.lt.scene_yaml.file
        and (ctx.lt.scene_yaml is not ctx.lt.task_yaml or loc.yaml_path.startswith("scene"))
    )
    return "CS114" if in_scene and d.code in _SCENE_CODES else "CS115"


@_check
def check_compiles(ctx: LintContext) -> Iterator[Finding]:
    """CS114/CS115/CS116: compile the task; each refusal is a finding."""
    if not ctx.compile:
        return
    from costream_compiler.compiler import compile_loaded

    try:
        compile_loaded(ctx.lt)
    except InputError as e:
        for d in e.diagnostics:
            rule = rule_for(d, ctx)
            loc = d.location
            msg = d.message + (f" (expected {d.expected})" if d.expected else "")
            if d.choices:
                msg += "; valid choices: " + ", ".join(d.choices[:30])
            yield Finding(
                rule,
                RULES[rule].severity,
                msg,
                loc.file if loc else str(ctx.lt.task_path),
                loc.line if loc else None,
                loc.column if loc else None,
                loc.yaml_path if loc else "",
                end_column=loc.end_column if loc else None,
                source_line=loc.source_line if loc else None,
                suggestion=d.suggestion,
                extra={"from": "compile"},
            )
