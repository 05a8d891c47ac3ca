"""``costream draft INSTRUCTION --scene SCENE``: the command (registered by ``cli.py``).

Exit codes: 0 the drafted task compiles and its plan verifies; 1 the rounds, tokens or
time ran out first (the last diagnostics printed, every round kept in the run folder);
2 invalid input (the scene, ``-o``, no client package, no key, the model unreachable).
"""

from __future__ import annotations

import os
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Optional

import typer

from costream_compiler.cli import app

#: where run folders go without --run-dir (``runs/`` is git-ignored, as for compile)
DEFAULT_RUNS = Path("runs")
#: one request's time limit (--timeout bounds the draft; it is checked before each request)
REQUEST_TIMEOUT_S = 300.0


def _run_dir(given: Path | None) -> Path:
    if given is not None:
        return given
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    base = DEFAULT_RUNS / f"draft-{stamp}"
    path, i = base, 2
    while path.exists():
        path, i = base.with_name(f"{base.name}-{i}"), i + 1
    return path


def _check_output(output: Path, scene: Path) -> None:
    """``-o`` must sit beside the scene (the task names it by file name) and not be it."""
    from costream_plan.safe_io import SafeIOError, check_output_path

    check_output_path(output, what="task file")
    if output.resolve().parent != scene.resolve().parent:
        raise SafeIOError(
            output,
            f"must be in the scene's folder {scene.resolve().parent} (the task names its "
            f"scene as '{scene.name}', relative to its own folder)",
        )
    if output.exists() and scene.exists() and os.path.samefile(output, scene):
        raise SafeIOError(output, "is the scene file; refusing to overwrite it")


def _print_diagnostics(diags: list[dict], echo) -> None:  # type: ignore[no-untyped-def]
    for d in diags:
        where = ":".join(str(x) for x in (d.get("file"), d.get("line"), d.get("column")) if x)
        path = f" {d['path']}:" if d.get("path") else ""
        choices = f"; valid choices: {', '.join(d['choices'])}" if d.get("choices") else ""
        echo(
            f"{d.get('severity', 'error')}: {where}{path} [{d.get('rule')}] "
            f"{d.get('message')}{choices}"
        )


@app.command()
def draft(
    instruction: Annotated[str, typer.Argument(help="what the robot should do")],
    scene: Annotated[Path, typer.Option("--scene", help="Scene Summary YAML file")],
    model: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="model name (default: $COSTREAM_LLM_MODEL)", show_default=False),
    ] = None,
    base_url: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            "--base-url",
            help="OpenAI-compatible endpoint, e.g. http://localhost:8000/v1 for vLLM "
            "(default: $COSTREAM_LLM_BASE_URL, else the OpenAI API)",
            show_default=False,
        ),
    ] = None,
    max_rounds: Annotated[int, typer.Option(min=1, max=20, help="rounds at most")] = 4,
    max_tokens: Annotated[
        int, typer.Option(min=1000, help="tokens at most, prompts and replies together")
    ] = 200_000,
    timeout: Annotated[
        float, typer.Option(min=1.0, help="seconds at most for the whole draft")
    ] = 600.0,
    structured: Annotated[
        bool,
        typer.Option(
            "--structured/--plain",
            help="ask for the task file's JSON Schema as response_format (a server that "
            "rejects it is asked in plain text)",
        ),
    ] = True,
    platform: Annotated[str, typer.Option(help="platform calibration")] = "franka_panda",
    output: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option(
            "-o",
            "--output",
            help="write the task file here, in the scene's folder (default: print it)",
            show_default=False,
        ),
    ] = None,
    run_dir: Annotated[
        Optional[Path],  # noqa: UP045
        typer.Option(
            "--run-dir",
            help="folder for every round's reply, task file, diagnostics and the transcript "
            "(default: runs/draft-TIMESTAMP)",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Ask a chat model for a task file; compile and verify it, send back the diagnostics.

    Stops when the task compiles and its plan verifies, or after the rounds.
    """
    import json

    from costream_compiler.cli import _fail
    from costream_compiler.draft.client import ChatModel, ModelError
    from costream_compiler.draft.loop import Limits
    from costream_compiler.draft.loop import draft as run_draft
    from costream_compiler.errors import CostreamError
    from costream_compiler.json_schemas import schema_text
    from costream_compiler.prompt import estimate_tokens, render_prompt
    from costream_plan.safe_io import SafeIOError, write_text_atomic

    def err(msg: str) -> None:
        typer.echo(f"error: {msg}", err=True)

    model = model or os.environ.get("COSTREAM_LLM_MODEL")
    base_url = base_url or os.environ.get("COSTREAM_LLM_BASE_URL") or None
    if not model:
        err("no model: give --model NAME or set COSTREAM_LLM_MODEL")
        raise typer.Exit(2)
    folder = _run_dir(run_dir)
    try:
        if output is not None:
            _check_output(output, scene)
        if folder.exists():
            raise SafeIOError(folder, "exists already; give a new --run-dir")
        prompt = render_prompt(instruction, scene, platform=platform)
    except (CostreamError, SafeIOError) as e:
        _fail(e)
    typer.echo(
        f"prompt: {len(prompt)} characters, about {estimate_tokens(prompt)} tokens "
        "(characters / 4)",
        err=True,
    )
    schema = None
    if structured:  # the task file's schema, its scene the given file's name only
        schema = json.loads(schema_text("task"))
        schema["properties"]["scene"] = {"type": "string", "enum": [scene.name]}
    try:
        chat = ChatModel(model, base_url, schema=schema, timeout_s=REQUEST_TIMEOUT_S)
    except ModelError as e:
        err(str(e))
        raise typer.Exit(2) from None
    try:
        with chat:
            result = run_draft(
                prompt,
                scene,
                chat,
                folder,
                Limits(max_rounds, max_tokens, timeout),
                echo=lambda s: typer.echo(s, err=True),
            )
    except CostreamError as e:
        _fail(e)
    if result.stop_reason == "model":
        err(f"{result.error} (run folder {folder})")
        raise typer.Exit(2)
    if not result.converged:
        if result.last is not None:
            _print_diagnostics(result.last.diagnostics, lambda s: typer.echo(s, err=True))
        err(
            f"no task that compiles and verifies after {len(result.rounds)} round(s) "
            f"(stopped: {result.stop_reason} limit); every round is in {folder}"
        )
        raise typer.Exit(1)
    assert result.task_text is not None
    n = len(result.rounds)
    if output is None:
        typer.echo(result.task_text, nl=False)
        typer.echo(f"drafted in {n} round(s); run folder {folder}", err=True)
        return
    try:
        write_text_atomic(output, result.task_text, what="task file")
    except SafeIOError as e:
        _fail(e)
    typer.echo(f"drafted {output} in {n} round(s) ({result.tokens} tokens); run folder {folder}")
