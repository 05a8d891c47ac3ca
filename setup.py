"""Build the compiled kernels (everything else is configured in pyproject.toml).

``costream_runtime._tick`` (the control tick) and ``costream_runtime.tactile._nfsample``
(NormalFlow's bilinear sampling) are each one C file using only Python's own C API (no
numpy headers). They are optional: without a C compiler the install still succeeds and
the runtime uses the pure-Python references (``runtime/tick.py``, ``_sample_python`` in
``runtime/tactile/normalflow.py``), which compute the same numbers, more slowly.
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "costream_runtime._tick",
            sources=["runtime/_tick.c"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
            optional=True,
        ),
        Extension(
            "costream_runtime.tactile._nfsample",
            sources=["runtime/tactile/_nfsample.c"],
            extra_compile_args=["-O2", "-std=c11", "-Wall", "-Wextra", "-Wno-unused-parameter"],
            optional=True,
        ),
    ]
)
