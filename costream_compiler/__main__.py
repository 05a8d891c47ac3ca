"""``python -m costream_compiler`` — the same CLI as the ``costream`` command."""

from costream_compiler.cli import main

main()
