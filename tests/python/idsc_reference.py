#!/usr/bin/env python3
"""Independent NumPy/SciPy implementation of the IDSC descriptor and DP matching.

Used to measure the Rust implementation (src/recognition/posture) against a second implementation
on the same inputs: prints per-descriptor and per-match timings and the pairwise DP costs, and,
with --golden, compares contours / inner distances / histograms / costs with the authors' outputs
in shared/data/idsc-reference.

Inputs are binary PBM masks (P1 or P4; several P4 records may be concatenated in one file, as in
shared/data/hand-silhouettes-stes/derived). Write the reference GIFs as PBM with
`cargo run --release --example export_pbm` (scratch crate) or any converter.

Usage:
  python3 tests/python/idsc_reference.py --masks /tmp/idsc_ref_masks/*.pbm \
      [--golden ../shared/data/idsc-reference] [--n 100] [--repeat 3]
  python3 tests/python/idsc_reference.py --records .../test_667_images_64x64.pbm --count 20

Method (same facts as the Rust module doc): iso-contour at 0.8 after 5 px padding, CCW in
(column,row), start at the smallest row (then column), n samples at arc length k*L/n of the open
polyline; visibility of rounded points by max(|dx|,|dy|) interior samples rounded half-up;
inner distance = shortest path (Floyd-Warshall); inner angle = first-edge direction (longest
first edge among tied shortest paths) minus the central-difference tangent, wrapped;
log-1.5 distance bins with a = (1.5^(0.75 n_d) - 1)/mean; ceil angle bins; counts / (n-1);
chi-square without 1/2; DP with tau = 0.6 and the reference's boundary D(0,0) = min(A00, tau),
minimised over all circular shifts of the second shape.
"""
import argparse
import os
import sys
import time

import numpy as np
from scipy.sparse.csgraph import shortest_path


def read_pbm_records(path):
    data = open(path, "rb").read()
    pos = 0
    out = []

    def skip():
        nonlocal pos
        while pos < len(data):
            if data[pos:pos + 1] == b"#":
                while pos < len(data) and data[pos:pos + 1] != b"\n":
                    pos += 1
            elif data[pos:pos + 1].isspace():
                pos += 1
            else:
                break

    def num():
        nonlocal pos
        start = pos
        while pos < len(data) and data[pos:pos + 1].isdigit():
            pos += 1
        return int(data[start:pos])

    while True:
        skip()
        if pos >= len(data):
            break
        magic = data[pos:pos + 2]
        pos += 2
        skip()
        w = num()
        skip()
        h = num()
        if magic == b"P4":
            pos += 1
            rb = (w + 7) // 8
            raw = np.frombuffer(data[pos:pos + rb * h], dtype=np.uint8).reshape(h, rb)
            pos += rb * h
            bits = np.unpackbits(raw, axis=1)[:, :w]
            out.append(bits.astype(bool))
        elif magic == b"P1":
            vals = []
            while len(vals) < w * h:
                skip()
                vals.append(data[pos:pos + 1] == b"1")
                pos += 1
            out.append(np.array(vals, dtype=bool).reshape(h, w))
        else:
            raise ValueError(f"{path}: unsupported magic {magic!r}")
    return out


def largest_blob(mask):
    from scipy.ndimage import label
    lab, n = label(mask)  # 4-connectivity (default structure)
    if n == 0:
        raise ValueError("empty mask")
    sizes = np.bincount(lab.ravel())[1:]
    return lab == (1 + int(np.argmax(sizes)))


def iso_contour(mask, level=0.8):
    """Marching squares on a padded binary mask: list of loops of (x, y) points."""
    h, w = mask.shape
    v = mask.astype(np.int8)
    # edge ids: horizontal (x,y)-(x+1,y) -> ('h', x, y); vertical (x,y)-(x,y+1) -> ('v', x, y)
    nbr = {}

    def link(a, b):
        nbr.setdefault(a, []).append(b)
        nbr.setdefault(b, []).append(a)

    tl = v[:-1, :-1]
    tr = v[:-1, 1:]
    br = v[1:, 1:]
    bl = v[1:, :-1]
    code = tl | (tr << 1) | (br << 2) | (bl << 3)
    ys, xs = np.nonzero((code != 0) & (code != 15))
    for y, x in zip(ys.tolist(), xs.tolist()):
        c = int(code[y, x])
        top, bottom, left, right = ("h", x, y), ("h", x, y + 1), ("v", x, y), ("v", x + 1, y)
        if c in (1, 14):
            link(top, left)
        elif c in (2, 13):
            link(top, right)
        elif c in (4, 11):
            link(right, bottom)
        elif c in (8, 7):
            link(bottom, left)
        elif c in (3, 12):
            link(left, right)
        elif c in (6, 9):
            link(top, bottom)
        elif c == 5:
            link(top, left)
            link(right, bottom)
        elif c == 10:
            link(top, right)
            link(bottom, left)

    def point(e):
        kind, x, y = e
        x1, y1 = (x + 1, y) if kind == "h" else (x, y + 1)
        a, b = v[y, x], v[y1, x1]
        t = (level - a) / (b - a)
        return (x + t * (x1 - x), y + t * (y1 - y))

    seen = set()
    loops = []
    for start in nbr:
        if start in seen:
            continue
        lp = []
        prev, cur = None, start
        while True:
            seen.add(cur)
            lp.append(point(cur))
            a, b = nbr[cur]
            nxt = a if a != prev else b
            prev, cur = cur, nxt
            if cur == start or cur in seen:
                break
        loops.append(lp)
    return loops


def sample_contour(mask, n=100, pad=5, level=0.8):
    m = np.pad(largest_blob(mask), pad)
    loops = iso_contour(m, level)
    c = np.array(max(loops, key=len), dtype=float)
    x, y = c[:, 0], c[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    if area < 0:
        c = c[::-1]
    order = np.lexsort((c[:, 0], c[:, 1]))
    c = np.roll(c, -int(order[0]), axis=0)
    seg = np.hypot(*np.diff(c, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = cum[-1] * np.arange(n) / n
    px = np.interp(s, cum, c[:, 0])
    py = np.interp(s, cum, c[:, 1])
    return m, np.stack([px, py], axis=1)


def idsc(mask_padded, pts, n_d=8, n_t=12, base=1.5):
    n = len(pts)
    r = np.floor(pts + 0.5).astype(np.int64)
    dx = r[None, :, 0] - r[:, None, 0]
    dy = r[None, :, 1] - r[:, None, 1]
    R = np.hypot(dx, dy)
    m = np.maximum(np.abs(dx), np.abs(dy))
    vis = np.zeros((n, n), dtype=bool)
    iu, ju = np.triu_indices(n, 1)
    h, w = mask_padded.shape
    for i, j in zip(iu.tolist(), ju.tolist()):
        mm = int(m[i, j])
        if mm <= 1:
            vis[i, j] = True
            continue
        k = np.arange(1, mm)
        xs = (2 * (r[i, 0] * mm + k * dx[i, j]) + mm) // (2 * mm)
        ys = (2 * (r[i, 1] * mm + k * dy[i, j]) + mm) // (2 * mm)
        ok = (xs >= 0) & (ys >= 0) & (xs < w) & (ys < h)
        vis[i, j] = bool(ok.all() and mask_padded[ys, xs].all())
    idx = np.arange(n)
    vis[idx, (idx + 1) % n] = True
    vis = vis | vis.T
    np.fill_diagonal(vis, False)
    W = np.where(vis, R, 0.0)
    D = shortest_path(W, method="FW", directed=False)
    t = np.arctan2(np.roll(pts[:, 1], -1) - np.roll(pts[:, 1], 1), np.roll(pts[:, 0], -1) - np.roll(pts[:, 0], 1))
    # first hop: j itself if visible, else the neighbour k with the longest edge on a shortest path
    A = np.zeros((n, n))
    Wv = np.where(vis, R, np.inf)
    for i in range(n):
        tot = Wv[i][:, None] + D  # tot[k, j] = w(i,k) + d(k,j)
        ok = tot <= D[i][None, :] + 1e-9 * (1 + D[i][None, :])
        score = np.where(ok, Wv[i][:, None], -1.0)
        k = np.argmax(score, axis=0)
        k = np.where(vis[i], idx, k)
        ang = np.arctan2(pts[k, 1] - pts[i, 1], pts[k, 0] - pts[i, 0]) - t[i]
        A[i] = (ang + np.pi) % (2 * np.pi) - np.pi
    off = ~np.eye(n, dtype=bool)
    a = (base ** (0.75 * n_d) - 1) / D[off].mean()
    db = np.clip(np.floor(np.log(a * D + 1) / np.log(base)), 1, n_d).astype(int) - 1
    tb = np.clip(np.ceil((A + np.pi) / (2 * np.pi / n_t)), 1, n_t).astype(int) - 1
    H = np.zeros((n, n_d * n_t))
    rows = np.repeat(idx, n - 1)
    cols = (db + tb * n_d)[off]
    np.add.at(H, (rows, cols), 1.0)
    return H / (n - 1), D, A


def chi2(h1, h2):
    s = h1[:, None, :] + h2[None, :, :]
    d = h1[:, None, :] - h2[None, :, :]
    return np.where(s > 1e-6, d * d / np.where(s > 1e-6, s, 1.0), 0.0).sum(axis=2)


def dp_all_shifts(C, tau=0.6):
    """DP for every circular shift of shape 2 at once (vectorised over shifts)."""
    n1, n2 = C.shape
    cols = (np.arange(n2)[None, :] + np.arange(n2)[:, None]) % n2  # [shift, j]
    A = C[:, cols]  # [i, shift, j]
    D = np.empty((n2, n2))  # current row: [shift, j]
    D[:, 0] = np.minimum(A[0, :, 0], tau)
    for j in range(1, n2):
        D[:, j] = np.minimum(A[0, :, j] + j * tau, D[:, j - 1] + tau)
    jt = np.arange(n2) * tau
    for i in range(1, n1):
        P = D
        D = np.empty_like(P)
        D[:, 0] = np.minimum(A[i, :, 0] + i * tau, P[:, 0] + tau)
        g = np.minimum(P[:, :-1] + A[i, :, 1:], P[:, 1:] + tau)
        # horizontal moves: running minimum of (g - j*tau), anchored at D[:, 0]
        g0 = np.concatenate([D[:, :1], g], axis=1) - jt[None, :]
        D = np.minimum.accumulate(g0, axis=1) + jt[None, :]
    costs = D[:, -1]
    s = int(np.argmin(costs))
    return float(costs[s]), s


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--masks", nargs="*", default=[])
    ap.add_argument("--records")
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--golden")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    shapes = []
    for p in args.masks:
        shapes.append((os.path.splitext(os.path.basename(p))[0], read_pbm_records(p)[0]))
    if args.records:
        for k, m in enumerate(read_pbm_records(args.records)[: args.count]):
            shapes.append((f"record-{k}", m))
    if not shapes:
        ap.error("no input")
    descs = {}
    t0 = time.perf_counter()
    for _ in range(args.repeat):
        for name, m in shapes:
            mp, pts = sample_contour(m, args.n)
            H, D, A = idsc(mp, pts)
            descs[name] = (pts, H, D, A)
    td = (time.perf_counter() - t0) / (args.repeat * len(shapes))
    print(f"python IDSC: {td * 1e3:.1f} ms/descriptor (n={args.n})")
    names = [s[0] for s in shapes]
    t0 = time.perf_counter()
    costs = {}
    for a in names:
        for b in names:
            c, s = dp_all_shifts(chi2(descs[a][1], descs[b][1]))
            costs[(a, b)] = c
    tm = (time.perf_counter() - t0) / (len(names) ** 2)
    print(f"python match (chi2 + DP over all {args.n} shifts): {tm * 1e3:.2f} ms/match")
    for (a, b), c in costs.items():
        print(f"{a}\t{b}\tdp_cost={c:.6f}")
    if args.golden:
        ref = {}
        for line in open(os.path.join(args.golden, "pair_costs.tsv")):
            f = line.rstrip("\n").split("\t")
            ref[(f[0], f[1])] = float(f[2].split("=")[1])
        for name in names:
            cp = os.path.join(args.golden, f"{name}_contour.csv")
            if not os.path.exists(cp):
                continue
            gc = np.loadtxt(cp, delimiter=",") - 1
            gd = np.loadtxt(os.path.join(args.golden, f"{name}_innerdist.csv"), delimiter=",")
            gh = np.loadtxt(os.path.join(args.golden, f"{name}_sc.csv"), delimiter=",").T
            pts, H, D, _ = descs[name]
            print(f"golden {name}: contour max|d| {np.abs(pts - gc).max():.2e}, inner-dist max|d| "
                  f"{np.abs(D - gd).max():.2e}, histogram entries equal {np.mean(np.abs(H - gh) < 1e-6) * 100:.3f} %")
        for (a, b), c in costs.items():
            if (a, b) in ref and ref[(a, b)] > 0:
                print(f"golden cost {a}->{b}: ref {ref[(a, b)]:.6f} ours {c:.6f} rel err {abs(c - ref[(a, b)]) / ref[(a, b)]:.2e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
