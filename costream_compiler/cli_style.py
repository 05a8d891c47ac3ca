"""How ``costream --help`` reads: clean usage lines and flags without a type.

Typer 0.29 writes a required argument as ``{task}`` in the usage line and gives every flag
a ``<bool>`` type column (``--help <bool>``). :class:`CleanCommand` writes the usage line
the way click, git and ruff do (``costream compile [OPTIONS] TASK``, ``[PATHS]...`` for an
optional list) and leaves a flag's type column empty; :class:`CleanGroup` does the same for
the top level. :func:`use_clean_help` puts every registered command on it, so a command
added later needs no ``cls=`` of its own. Only click's public ``Command`` API is overridden
(``collect_usage_pieces``, ``get_params``); ``tests/compiler/test_cli_hygiene.py`` holds the
help text so a Typer upgrade that changes this shows up there.
"""

from __future__ import annotations

from typing import Any

import typer
from typer.core import TyperCommand, TyperGroup


def _untyped_flags(params: list[Any]) -> list[Any]:
    for p in params:
        if getattr(p, "is_flag", False) and getattr(p, "metavar", "") is None:
            p.metavar = ""  # the type column shows the metavar when one is set: nothing
    return params


def _argument_piece(p: Any) -> str:
    name = str(p.metavar or p.name or "arg").upper()
    if not p.required:
        name = f"[{name}]"
    return name + ("..." if p.nargs != 1 else "")


class CleanCommand(TyperCommand):
    """A Typer command with a usage line such as ``[OPTIONS] TASK`` and untyped flags."""

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        pieces += [
            _argument_piece(p) for p in self.get_params(ctx) if p.param_type_name == "argument"
        ]
        return pieces

    def get_params(self, ctx: Any) -> list[Any]:
        return _untyped_flags(super().get_params(ctx))


class CleanGroup(TyperGroup):
    """The top-level group: untyped flags (``--help``, ``--version``)."""

    def get_params(self, ctx: Any) -> list[Any]:
        return _untyped_flags(super().get_params(ctx))


def use_clean_help(app: typer.Typer) -> None:
    """Render every command registered on ``app`` with :class:`CleanCommand`."""
    for info in app.registered_commands:
        if info.cls in (None, TyperCommand):
            info.cls = CleanCommand
