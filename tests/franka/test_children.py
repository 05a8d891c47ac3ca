"""Issue #30, defects 4 and 5: the hand's child process runs under the normal scheduler
even when the loop runs under SCHED_FIFO (libfranka's real-time mode; here ``chrt -f``),
ignores the terminal's Ctrl-C and hang-up (the parent stops the motion and ends it), and
does not outlive its parent, even one killed outright."""

from __future__ import annotations

import json
import os
import sys
import time

import pytest

SCRIPT = """
import json, os, signal, sys
from costream_runtime.franka.gripper import FrankaHand
hand = FrankaHand("127.0.0.1")
pid = hand.pid
mask = next(int(l.split()[1], 16) for l in open(f"/proc/{pid}/status") if l.startswith("SigIgn:"))
print(json.dumps({"parent": os.sched_getscheduler(0), "child": os.sched_getscheduler(pid),
                  "pid": pid, "ignores_int": bool(mask >> (signal.SIGINT - 1) & 1),
                  "ignores_hup": bool(mask >> (signal.SIGHUP - 1) & 1)}), flush=True)
os.kill(os.getpid(), signal.SIGKILL)  # the parent dies without a word to its child
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "State:\tZ" not in f.read()
    except FileNotFoundError:
        return False


def test_the_hand_process_is_not_real_time_ignores_ctrl_c_and_ends_with_its_parent(franka_sim):
    if not franka_sim.server.fifo:
        pytest.skip("SCHED_FIFO is not allowed here")
    r = franka_sim.run([sys.executable, "-c", SCRIPT], timeout=60)
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("{"))
    got = json.loads(line)
    assert got["parent"] == os.SCHED_FIFO  # the loop's policy (chrt -f, as libfranka sets)
    assert got["child"] == os.SCHED_OTHER, got
    assert got["ignores_int"] and got["ignores_hup"], got
    t_end = time.monotonic() + 5.0
    while _alive(got["pid"]) and time.monotonic() < t_end:
        time.sleep(0.05)
    assert not _alive(got["pid"]), "the hand's process outlived its parent"
