"""How the robot run starts its helper processes (the hand's, the tactile tracker's).

``child_preexec`` runs in the forked child before it executes Python (``Popen``'s
``preexec_fn``), so it holds from the child's first instruction:

* **the normal scheduler** (``SCHED_OTHER``). libfranka sets the thread that creates the
  ``Robot`` to ``SCHED_FIFO`` 99 in real-time mode (``setCurrentThreadToHighestScheduler
  Priority``, ``src/control_loop.cpp``; the tests' ``chrt -f``), and a child inherits its
  parent's policy: a helper at 99 could preempt the 1 kHz loop.
* **Ctrl-C and a hang-up are the parent's.** A terminal's Ctrl-C (SIGINT) and hang-up
  (SIGHUP) go to the whole foreground process group; the parent stops the motion, writes
  its logs and then ends its children, so they ignore both (SIGTERM still ends them).
* **They end with their parent** (``PR_SET_PDEATHSIG``: SIGTERM when the parent dies, even
  by SIGKILL), so no helper outlives a run.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def child_preexec() -> None:  # pragma: no cover - runs in the forked child
    with contextlib.suppress(AttributeError, OSError):
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
