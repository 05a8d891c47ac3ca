"""Runs the reference NormalFlow on frames saved by ``bench_normalflow.py --side-by-side``.

Started by that benchmark with the Python of a separate virtual environment that has the
reference's dependencies (numpy, scipy, ``opencv-python-headless<5``); it imports only
numpy and the reference (``../shared/refs/normalflow``, put on ``sys.path`` here), never
this project. Input: an ``.npz`` with ``G, H, C`` per frame (gradient map, height map in
pixels, contact mask), ``pairs`` (reference index, target index) and ``init`` (4x4 start
per pair). Output: an ``.npz`` with the estimates ``T`` (4x4, NaN when it raised
``LoseTrackError``) and the time of each call (target ``Frame`` construction, which
computes the target's normal and Laplacian maps, plus ``normalflow``).

Run: ``REF_PYTHON benchmarks/normalflow_ref_driver.py IN.npz OUT.npz``
"""

from __future__ import annotations

import os

os.environ["OMP_NUM_THREADS"] = "1"
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["MKL_NUM_THREADS"] = "1"

import sys
import time
from pathlib import Path

import numpy as np

REFS = Path(__file__).resolve().parents[2] / "shared" / "refs" / "normalflow"


def main() -> None:
    src, dst = sys.argv[1], sys.argv[2]
    sys.path.insert(0, os.environ.get("NORMALFLOW_REF", str(REFS)))
    import cv2

    cv2.setNumThreads(1)
    from normalflow.registration import LoseTrackError, normalflow
    from normalflow.utils import Frame

    d = np.load(src)
    G, H, C, pairs, init = d["G"], d["H"], d["C"], d["pairs"], d["init"]
    ppmm = float(d["mm_per_pixel"])
    refs = {int(i): Frame(G[i], H[i], C[i]) for i in np.unique(pairs[:, 0])}
    out = np.full((len(pairs), 4, 4), np.nan)
    times = np.zeros(len(pairs))
    for k, (i, j) in enumerate(pairs):
        ref = refs[int(i)]
        t0 = time.perf_counter()
        try:
            tar = Frame(G[j], H[j], C[j])
            T0 = init[k].astype(np.float32)  # float64 breaks its cv2.remap maps
            T = normalflow(ref.N, ref.C, ref.H, ref.L, tar.N, tar.C, tar.H, tar.L, T0, ppmm)
            out[k] = T
        except LoseTrackError:
            pass
        times[k] = time.perf_counter() - t0
    np.savez(dst, T=out, times=times)


if __name__ == "__main__":
    main()
