"""CLI commands for spec tooling (``costream lint``, ``costream prompt``).

Registered on the main app by ``costream_compiler.cli`` importing this module.
"""

from __future__ import annotations

from costream_compiler.cli import app  # noqa: F401  (commands are added to this app)
