#!/usr/bin/env python3
"""Independent check of the Rust Arun solver (src/calibration/arun.rs).

Reads a JSON file with
    tracker_points: [[x, y, z], ...]   (frame P, metres)
    camera_points:  [[x, y, z], ...]   (frame C, metres)
    rotation:       3x3 row-major      (R from the Rust solver, camera = R @ tracker + t)
    translation:    [tx, ty, tz]
    tolerance:      optional, default 1e-9
computes R, t twice -- NumPy SVD of the cross-covariance (Arun/Umeyama) and SciPy's
Rotation.align_vectors on the centred sets -- prints both and exits non-zero unless both agree
with the given R, t to the tolerance (max absolute difference).

Needs numpy and scipy (pip install numpy scipy).
Usage: python3 tests/python/arun_reference.py pairs.json
"""
import json
import sys

import numpy as np
from scipy.spatial.transform import Rotation


def arun_numpy(p, c):
    pm, cm = p.mean(axis=0), c.mean(axis=0)
    h = (p - pm).T @ (c - cm)  # sum of (p_i - pm)(c_i - cm)^T
    u, _s, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T  # numpy sorts singular values: the last is the smallest
    return r, cm - r @ pm


def arun_scipy(p, c):
    pm, cm = p.mean(axis=0), c.mean(axis=0)
    # align_vectors(a, b) finds R minimising sum |a_i - R b_i|^2.
    rot = Rotation.align_vectors(c - cm, p - pm)[0]
    r = rot.as_matrix()
    return r, cm - r @ pm


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    with open(sys.argv[1]) as f:
        data = json.load(f)
    p = np.asarray(data["tracker_points"], dtype=float)
    c = np.asarray(data["camera_points"], dtype=float)
    r_given = np.asarray(data["rotation"], dtype=float)
    t_given = np.asarray(data["translation"], dtype=float)
    tol = float(data.get("tolerance", 1e-9))
    if p.shape != c.shape or p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3:
        print(f"bad point arrays: {p.shape} vs {c.shape}", file=sys.stderr)
        return 2
    np.set_printoptions(precision=15, suppress=False)
    ok = True
    for name, (r, t) in (("numpy svd", arun_numpy(p, c)), ("scipy align_vectors", arun_scipy(p, c))):
        dr = np.abs(r - r_given).max()
        dt = np.abs(t - t_given).max()
        good = dr <= tol and dt <= tol
        ok &= good
        print(f"{name}:\nR =\n{r}\nt = {t}\nmax |dR| = {dr:.3e}, max |dt| = {dt:.3e} -> {'OK' if good else 'MISMATCH'}")
    print(f"{len(p)} pairs, tolerance {tol:g}: {'PASS' if ok else 'FAIL'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
