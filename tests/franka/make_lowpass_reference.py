"""Regenerate ``data/lowpass_reference.npz``: libfranka's own ``lowpassFilter`` and
``cartesianLowpassFilter`` (``src/lowpass_filter.cpp``, compiled from libfranka's sources
with Eigen) on commands recorded from a franka-sim run of the drill plan's first two
stages (position loop: the poses sent; the tick's joint torques of the same run).

    python tests/franka/make_lowpass_reference.py LIBFRANKA_SRC EIGEN_INCLUDE RUN_DIR

LIBFRANKA_SRC holds ``src/lowpass_filter.cpp`` and ``include/franka/lowpass_filter.h``
(``fetch github:frankaemika/libfranka``; generated at commit 155ddac), RUN_DIR a run
folder with ``stream.npz`` and ``log.npz`` (tests/franka/_driver.py).
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

MAIN = r"""
#include <cstdio>
#include <array>
#include <franka/lowpass_filter.h>
int main() {
  char kind; double dt, fc;
  while (std::scanf(" %c %lf %lf", &kind, &dt, &fc) == 3) {
    if (kind == 's') {
      double y, yl; std::scanf("%lf %lf", &y, &yl);
      std::printf("%.17g\n", franka::lowpassFilter(dt, y, yl, fc));
    } else {
      std::array<double, 16> y{}, yl{};
      for (auto& v : y) std::scanf("%lf", &v);
      for (auto& v : yl) std::scanf("%lf", &v);
      auto o = franka::cartesianLowpassFilter(dt, y, yl, fc);
      for (double v : o) std::printf("%.17g ", v);
      std::printf("\n");
    }
  }
}
"""


def main() -> int:
    src, eigen, run = map(Path, sys.argv[1:4])
    stream, log = np.load(run / "stream.npz"), np.load(run / "log.npz")
    T = stream["cmd"]  # (n, 4, 4) poses sent, row-major
    tau = log["tau"]
    rng = np.random.default_rng(0)
    k = rng.choice(len(T) - 60, 300, replace=False)
    lag = rng.choice([1, 5, 50], 300)  # consecutive commands and larger steps
    poses = [(T[i + d], T[i]) for i, d in zip(k, lag, strict=True)]
    kt = rng.choice(len(tau) - 60, 300, replace=False)
    torques = [
        (tau[i + d, j], tau[i, j]) for i, d, j in zip(kt, lag, rng.integers(0, 7, 300), strict=True)
    ]
    fcs = rng.choice([100.0, 100.0, 30.0, 500.0], 300)
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "main.cpp").write_text(MAIN)
        exe = Path(d) / "lp"
        subprocess.run(
            [
                "g++",
                "-O2",
                "-std=c++17",
                f"-I{src / 'include'}",
                f"-I{eigen}",
                str(src / "src" / "lowpass_filter.cpp"),
                str(Path(d) / "main.cpp"),
                "-o",
                str(exe),
            ],
            check=True,
        )
        lines = []
        for (y, yl), fc in zip(poses, fcs, strict=True):
            vals = " ".join(f"{v:.17g}" for v in (*y.T.reshape(16), *yl.T.reshape(16)))
            lines.append(f"c 0.001 {fc:.17g} {vals}")
        for (y, yl), fc in zip(torques, fcs, strict=True):
            lines.append(f"s 0.001 {fc:.17g} {y:.17g} {yl:.17g}")
        out = subprocess.run(
            [str(exe)], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True
        ).stdout.splitlines()
    pose_out = np.array([np.array(o.split(), float).reshape(4, 4).T for o in out[: len(poses)]])
    tau_out = np.array([float(o) for o in out[len(poses) :]])
    np.savez_compressed(
        Path(__file__).with_name("data") / "lowpass_reference.npz",
        pose_y=np.array([p[0] for p in poses]),
        pose_y_last=np.array([p[1] for p in poses]),
        pose_fc=fcs,
        pose_out=pose_out,
        tau_y=np.array([t[0] for t in torques]),
        tau_y_last=np.array([t[1] for t in torques]),
        tau_fc=fcs,
        tau_out=tau_out,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
