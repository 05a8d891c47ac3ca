"""The Franka Hand through libfranka's gripper API, off the 1 kHz loop, in its own process.

``franka::Gripper::move`` and ``::grasp`` block until the fingers stop (hundreds of ms), and
pylibfranka's bindings hold Python's GIL while they block (no ``gil_scoped_release`` in
``pylibfranka/src``; measured: a thread polling ``Gripper.read_once`` stalled the control
loop by up to 13 ms). So the hand runs in a child process: the control loop only posts the
newest :class:`~costream_runtime.gripper.GripperGoal` (a tuple compare per tick, a pipe
write on a new goal) and reads the last measured width, the grasp flag and whether a goal
is executing, as the child last reported them. Goals run in order; only the newest
waiting goal is kept. A gripper error is kept in :attr:`FrankaHand.error`. The child is
``python -m costream_runtime.franka.gripper HOST`` (JSON lines both ways); a reader thread
in this process waits on its output in ``os.read``, which releases the GIL.
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import sys
import threading
import time
from typing import Any

from costream_runtime.franka.child import child_preexec
from costream_runtime.gripper import GripperGoal

#: how often the child asks the hand for its width while no goal runs
POLL_PERIOD_S = 0.01
# state slots
_WIDTH, _MAX_WIDTH, _GRASPED, _BUSY, _READY, _DONE = range(6)


def _child(host: str) -> int:  # pragma: no cover - runs in the child process
    """``python -m costream_runtime.franka.gripper HOST``: goals as JSON lines on stdin;
    results and the hand's state (``["state", width, max_width, grasped, busy, ready,
    done]``) as JSON lines on stdout."""
    import select

    import pylibfranka as plf

    out = sys.stdout
    shared = [0.0] * 6
    last: list[float] = []

    def say(*msg: Any) -> None:
        out.write(json.dumps(msg) + "\n")
        out.flush()

    def publish() -> None:
        if shared != last:
            last[:] = shared
            say("state", *shared)

    try:
        g = plf.Gripper(host)
        st = g.read_once()
        shared[_WIDTH], shared[_MAX_WIDTH] = float(st.width), float(st.max_width)
        shared[_GRASPED] = float(bool(st.is_grasped))
    except Exception as e:
        say("error", f"{type(e).__name__}: {e}")
        return 1
    shared[_READY] = 1.0
    publish()
    stdin = sys.stdin
    while True:
        goal = None
        while select.select([stdin], [], [], 0 if goal else POLL_PERIOD_S)[0]:
            line = stdin.readline()
            if not line or line.strip() == "null":
                return 0
            goal = GripperGoal(*json.loads(line))  # the newest waiting goal wins
        if goal is None:
            try:
                shared[_WIDTH] = float(g.read_once().width)
            except Exception as e:
                say("error", f"{type(e).__name__}: {e}")
                return 1
            publish()
            continue
        shared[_BUSY] = 1.0
        publish()
        t0 = time.perf_counter()
        err = None
        try:
            if goal.action == "homing":  # libfranka's Gripper::homing (calibrates the width)
                ok = bool(g.homing())
            elif goal.action == "grasp":
                ok = bool(
                    g.grasp(
                        goal.width_m,
                        goal.speed_mps,
                        goal.force_n,
                        goal.epsilon_inner_m,
                        goal.epsilon_outer_m,
                    )
                )
            else:
                ok = bool(g.move(goal.width_m, goal.speed_mps))
            st = g.read_once()
            shared[_WIDTH] = float(st.width)
            shared[_GRASPED] = float(ok and goal.action == "grasp")
        except Exception as e:
            ok, err = False, f"{type(e).__name__}: {e}"
        shared[_DONE] += 1.0
        shared[_BUSY] = 0.0
        say("done", list(goal), ok, time.perf_counter() - t0)
        if err:
            say("error", err)
        publish()


class FrankaHand:
    """The hand at ``host`` (``pylibfranka.Gripper``), driven from a child process."""

    def __init__(self, host: str, timeout_s: float = 20.0) -> None:
        self._shared = [0.0] * 6
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "costream_runtime.franka.gripper", host],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            bufsize=1,
            preexec_fn=child_preexec,  # normal scheduler, Ctrl-C the parent's, ends with it
        )
        self.error: str | None = None
        #: what was executed: (goal, result, seconds) per goal, for the report and tests
        self.calls: list[tuple[GripperGoal, bool, float]] = []
        self._last_posted: GripperGoal | None = None
        self._posted = 0
        self._reader = threading.Thread(target=self._read_results, daemon=True)
        self._reader.start()
        t_end = time.monotonic() + timeout_s
        while self._shared[_READY] < 1.0:
            if self.error or self._proc.poll() is not None or time.monotonic() > t_end:
                why = self.error or "no answer"
                self.close()
                raise ConnectionError(f"the Franka Hand at {host}: {why}")
            time.sleep(0.01)

    def _read_results(self) -> None:
        for line in self._proc.stdout:  # blocks in os.read: the GIL is free meanwhile
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if msg[0] == "state":
                self._shared = [float(v) for v in msg[1:]]  # one reference swap: atomic
            elif msg[0] == "done":
                self.calls.append((GripperGoal(*msg[1]), bool(msg[2]), float(msg[3])))
            elif msg[0] == "error":
                self.error = self.error or msg[1]

    @property
    def width_m(self) -> float:
        return float(self._shared[_WIDTH])

    @property
    def max_width_m(self) -> float:
        return float(self._shared[_MAX_WIDTH])

    @property
    def is_grasped(self) -> bool:
        return bool(self._shared[_GRASPED] > 0.5)

    @property
    def busy(self) -> bool:
        """A goal is executing, or posted and not yet finished."""
        return bool(self._shared[_BUSY] > 0.5 or self._posted > self._shared[_DONE])

    def post(self, goal: GripperGoal | None) -> None:
        """Called every tick: send ``goal`` to the hand if it is new (cheap when it is not)."""
        if goal is None or goal == self._last_posted:
            return
        self._last_posted = goal
        self._posted += 1
        try:
            self._proc.stdin.write(json.dumps(list(goal)) + "\n")
            self._proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            self.error = self.error or "the gripper process has gone"

    @property
    def pid(self) -> int:
        return int(self._proc.pid)

    def home(self, timeout_s: float = 30.0) -> bool:
        """``Gripper::homing`` (the fingers close and open fully to calibrate the width),
        blocking until it ends; True when it succeeded."""
        n = len(self.calls)
        self.post(GripperGoal("homing", 0.0, 0.0, 0.0, 0.0, 0.0))  # type: ignore[arg-type]
        self.wait_idle(timeout_s)
        return len(self.calls) > n and self.calls[-1][1]

    def wait_idle(self, timeout_s: float = 10.0) -> None:
        t_end = time.monotonic() + timeout_s
        while self.busy and self._proc.poll() is None and time.monotonic() < t_end:
            time.sleep(0.01)

    def close(self) -> None:
        if self._proc.poll() is None:
            self.wait_idle(5.0)
        stop_child(self._proc, self._reader, 5.0)


def stop_child(proc: subprocess.Popen, reader: threading.Thread, wait_s: float) -> None:
    """Stop a line-protocol child process: ask (``null``), wait ``wait_s``, then kill;
    join its reader thread and close its pipes."""
    if proc.poll() is None:
        try:
            proc.stdin.write("null\n")
            proc.stdin.flush()
        except (BrokenPipeError, OSError, ValueError):
            pass
        try:
            proc.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=2.0)
    reader.join(timeout=2.0)
    for f in (proc.stdin, proc.stdout):
        with contextlib.suppress(OSError):
            f.close()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_child(sys.argv[1]))
