"""``costream draft``: a chat model writes the task file, the compiler checks it.

:mod:`~costream_compiler.draft.client` asks any OpenAI-compatible endpoint,
:mod:`~costream_compiler.draft.reply` takes the task file out of a reply as data,
:mod:`~costream_compiler.draft.check` loads, lints, compiles and verifies it,
:mod:`~costream_compiler.draft.loop` runs the bounded rounds and keeps the run folder,
:mod:`~costream_compiler.draft.cli` is the command. The prompt is ``costream prompt``'s
(:mod:`costream_compiler.prompt`).
"""
