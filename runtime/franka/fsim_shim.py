"""franka-sim with what a real arm has and franka-sim 1.1.7 lacks, for the tests.

Run by franka-sim's own interpreter (its virtual environment; nothing of the runtime is
imported here)::

    .cache/franka-sim/bin/python runtime/franka/fsim_shim.py CONTROL -- [franka-sim args]

``CONTROL`` is a file of JSON lines the client side appends to (``tests/franka/_driver.py
--inject``); each line is acted on once, as soon as it appears (polled every 5 ms):

* ``{"push": [fx, fy, fz, tx, ty, tz]}`` — from now on the environment pushes the arm's EE
  point with this wrench (N, N m; base axes): applied to the MuJoCo arm (``xfrc_applied``
  on the last link, moved to its centre of mass) and reported as libfranka documents a real
  arm reports it (``include/franka/robot_state.h``): ``O_F_ext_hat_K`` = the wrench the
  robot applies to the environment (the push's negative), ``K_F_ext_hat_K`` the same in
  the EE axes, ``tau_ext_hat_filtered = J^T O_F_ext_hat_K``. franka-sim itself reports
  zeros. ``{"push": null}`` ends the push.
* ``{"reflex": "cartesian_reflex" | "joint_reflex"}`` — the running motion is aborted with
  that error latched, as the robot's collision reflex does (franka-sim ignores
  ``setCollisionBehavior``); ``automaticErrorRecovery`` clears it as for any reflex.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import numpy as np

#: positions in libfranka's error array (``research_interface::robot::Error``, the order
#: of ``franka::Errors`` in ``src/errors.cpp``)
ERROR_INDEX = {"joint_reflex": 6, "cartesian_reflex": 7}

_push: list[np.ndarray | None] = [None]
_servers: list = []


def _install() -> None:
    from franka_sim import franka_sim_server as fss
    from franka_sim import mujoco_franka_sim as mfs

    init = fss.FrankaSimServer.__init__

    def server_init(self, *a, **k):
        init(self, *a, **k)
        _servers.append(self)

    fss.FrankaSimServer.__init__ = server_init

    apply_control = mfs.MujocoFrankaSim._apply_control

    def push_body(sim) -> int:
        if not hasattr(sim, "_shim_body"):
            import mujoco

            names = [
                mujoco.mj_id2name(sim.model, mujoco.mjtObj.mjOBJ_BODY, i) or ""
                for i in range(sim.model.nbody)
            ]
            sim._shim_body = next(i for i, n in enumerate(names) if n.endswith("link7"))
        return sim._shim_body

    def shim_apply(self) -> None:
        apply_control(self)
        b = push_body(self)
        F = _push[0]
        if F is None:
            self.data.xfrc_applied[b] = 0.0
            return
        ee = self.ee_pose()[:3, 3]  # the EE point (flange x F_T_EE)
        r = ee - self.data.xipos[b]
        self.data.xfrc_applied[b, :3] = F[:3]
        self.data.xfrc_applied[b, 3:] = F[3:] + np.cross(r, F[:3])

    mfs.MujocoFrankaSim._apply_control = shim_apply

    get_state = mfs.MujocoFrankaSim.get_robot_state

    def shim_state(self):
        s = get_state(self)
        F = _push[0]
        if F is None or s is None or "O_J_EE" not in s:
            return s
        O_F = -F  # "forces applied by the robot to the environment are positive"
        J = np.asarray(s["O_J_EE"], dtype=float).reshape(6, 7)
        R = np.asarray(s["O_T_EE"], dtype=float).reshape(4, 4).T[:3, :3]  # column-major
        s = dict(s)
        s["O_F_ext_hat_K"] = O_F.tolist()
        s["K_F_ext_hat_K"] = np.r_[R.T @ O_F[:3], R.T @ O_F[3:]].tolist()
        s["tau_ext_hat_filtered"] = (J.T @ O_F).tolist()
        return s

    mfs.MujocoFrankaSim.get_robot_state = shim_state


def _watch(control: Path) -> None:
    done = 0
    while True:
        time.sleep(0.005)
        try:
            lines = control.read_text().splitlines()
        except FileNotFoundError:
            continue
        for line in lines[done:]:
            if not line.strip():
                continue
            msg = json.loads(line)
            if "push" in msg:
                _push[0] = None if msg["push"] is None else np.asarray(msg["push"], float)
                print(f"fsim_shim: push {msg['push']}", flush=True)
            if "reflex" in msg:
                name = msg["reflex"]
                for srv in _servers:
                    srv._abort_with_error(ERROR_INDEX[name], f"{name} (injected by fsim_shim)")
                print(f"fsim_shim: reflex {name}", flush=True)
        done = len(lines)


def main() -> int:
    control = Path(sys.argv[1])
    args = sys.argv[2:]
    if args and args[0] == "--":
        args = args[1:]
    control.touch()
    _install()
    threading.Thread(target=_watch, args=(control,), daemon=True).start()
    from franka_sim.run_server import main as run

    sys.argv = ["run-franka-sim-server", *args]
    return run() or 0


if __name__ == "__main__":
    raise SystemExit(main())
