"""Build the compiled control tick (everything else is configured in pyproject.toml).

``costream_runtime._tick`` is one C file using only Python's own C API (no numpy headers).
It is optional: without a C compiler the install still succeeds and the runtime uses the
pure-Python tick (``runtime/tick.py``), which computes the same numbers, more slowly.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "costream_runtime._tick",
            sources=["runtime/_tick.c"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
            optional=True,
        )
    ]
)
