"""Growing one decision tree of seed 000's pixel tests (classification, or Hough with offsets).

The tree grows level by level inside numba. Every node draws a fresh set of random candidate
tests (counter-based from (tree seed, node, test index), so the tree does not depend on the
thread count) and tries each against its own candidate thresholds: the test's responses on
`thresholds` random samples of the node (the same samples for all its tests), or on every sample
of a node that has no more samples than that (all distinct splits). A sample goes left when its
response is <= the threshold. All (node, chunk of tests) work items of a level run in one
numba.prange loop, so many small deep nodes cost one thread synchronisation, not one each.

For speed (measured on this 2-core machine while tuning; see benchmarks/forests.py): a work item
computes the responses of a block of samples for its tests sample-major (a sample's image stays
in cache while the tests read it), then for each test adds (response <= threshold) into left
counts per class and threshold, a branch-free loop the compiler vectorises (no sorting, no
binary search); the hot loops are compiled without reference counting (pixeltests.kernel).

Objectives (higher gain is better; the best test over all candidates wins, ties to the first):
  class   Shannon entropy, seed 000 Eq. 2/3: gain = N H(parent) - N_l H(left) - N_r H(right),
          computed with a table of n ln n.
  offset  Hough forests, seed 000 Eq. 4: D = sum over the node's visible samples of the distance
          of p to the node's mean p; gain = D(parent) - D(left) - D(right). `spread` picks
          d = Euclidean distance ("euclidean", Eq. 4 as written; a second pass over the samples)
          or its square ("squared", Gall et al.'s sum of squared offsets; from position sums).
In a Hough tree each node draws its objective at random (offset with probability
`regression_p`), falls back to the other one when the drawn one cannot split (no visible
samples to regress, or a class-pure node), and records the choice.

A node becomes a leaf when it holds fewer than 2 * min_samples samples (every node keeps at least
min_samples), reaches max_depth, is pure (nothing left to gain), or no candidate gains anything.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from .pixeltests import feature, inline, kernel, random_test, stream, uniform

CLASSIFY, HOUGH = 0, 1
SPREADS = ("squared", "euclidean")
OBJ_LEAF, OBJ_CLASS, OBJ_OFFSET = -1, 0, 1
_EPS = 1e-9
# Loop blocking of the split search (tuned on 64x64 images): a block of BLOCK samples (their
# images fit in L2) is read by every test of a parallel work item of TEST_CHUNK tests, SUB_CHUNK
# tests at a time (their responses, thresholds and counts stay in L1/L2).
TEST_CHUNK = 640
SUB_CHUNK = 128
BLOCK = 64


@inline
def _nh(cnt, row, K, nlogn):
    """N H(node) = N ln N - sum_c n_c ln n_c (Eq. 2 times N) of counts cnt[row, :K]."""
    n = 0
    s = 0.0
    for k in range(K):
        n += cnt[row, k]
        s -= nlogn[cnt[row, k]]
    return s + nlogn[n]


@inline
def _sse(nv, sr, sc, sq):
    """Sum of squared distances to the mean from count, sums and sum of squares."""
    if nv <= 0:
        return 0.0
    v = sq - (sr * sr + sc * sc) / nv
    return v if v > 0.0 else 0.0


@kernel
def _responses(X, img, frames, idx, i0, i1, ckind, cpar, a0, na, outside, Rb):
    """Rb[i - i0, jj] = response of chunk test a0 + jj on sample idx[i], sample-major (each
    sample's image is read by all the tests while it is in cache)."""
    for i in range(i0, i1):
        q = idx[i]
        im = img[q]
        for jj in range(na):
            Rb[i - i0, jj] = feature(X, im, frames, q, ckind[a0 + jj], cpar, a0 + jj, outside)


@kernel
def _search(j0, nj, X, img, frames, ys, ps, idx, s, e, tidx, K, obj, spread, min_samples,
            kind_cdf, lo, hi, outside, seed, node, nlogn, parent, tot, tsum,
            ckind, cpar, cgain, cthr, Rb, thr, lc, ls, lr, eu):
    """Draw tests j0..j0+nj-1 of a node (samples idx[s:e]) and find each one's best threshold.

    The candidate thresholds of a test are its responses on the node's threshold samples idx[tidx]
    (n_thr random ones, or all of a small node: then every distinct split is tried). For each
    sample and threshold the kernel adds (response <= threshold) to the left count of the
    sample's class: a fixed-length, branch-free loop the compiler vectorises; no sorting.
    ys, ps: class and position of the sample at each idx position. tot (K,) class counts and
    tsum (3,) visible position sums (row, col, squared norm) of the node. Results and buffers
    (from the caller) have one row per chunk test: ckind, cpar (test), cgain, cthr (best gain,
    -1 when no split is valid, and its threshold); Rb (BLOCK, SUB_CHUNK) responses, thr (nj, T),
    lc (nj, K, T) left class counts, ls (nj, 3, T) left position sums, eu (nj, T, 7) Euclidean
    scratch (or empty); lr (2, K)."""
    m = e - s
    T = tidx.shape[0]
    for jj in range(nj):
        st = stream(seed, node, j0 + jj)
        st, kd = random_test(st, kind_cdf, lo, hi, cpar, jj)
        ckind[jj] = kd
    # 1. thresholds: the responses of the threshold samples
    for k in range(T):
        q = idx[tidx[k]]
        im = img[q]
        for jj in range(nj):
            thr[jj, k] = feature(X, im, frames, q, ckind[jj], cpar, jj, outside)
    # 2. left counts (and position sums) for every threshold, over blocks of samples whose
    #    images stay in cache while sub-chunks of tests read them
    for jj in range(nj):
        for k in range(T):
            for c in range(K):
                lc[jj, c, k] = 0
            ls[jj, 0, k] = 0.0
            ls[jj, 1, k] = 0.0
            ls[jj, 2, k] = 0.0
    B, SUB = Rb.shape
    for i0 in range(s, e, B):
        i1 = min(e, i0 + B)
        for a0 in range(0, nj, SUB):
            a1 = min(nj, a0 + SUB)
            _responses(X, img, frames, idx, i0, i1, ckind, cpar, a0, a1 - a0, outside, Rb)
            for jj in range(a0, a1):
                for i in range(i0, i1):
                    f = Rb[i - i0, jj - a0]
                    c = ys[i]
                    for k in range(T):
                        lc[jj, c, k] += f <= thr[jj, k]
                    if obj == 1 and c == 1:
                        pr, pc = ps[i, 0], ps[i, 1]
                        pq = pr * pr + pc * pc
                        for k in range(T):
                            w = 1.0 if f <= thr[jj, k] else 0.0
                            ls[jj, 0, k] += w * pr
                            ls[jj, 1, k] += w * pc
                            ls[jj, 2, k] += w * pq
    euclid = obj == 1 and spread == 1
    for jj in range(nj):
        # 3. gain of every threshold; lr rows = left, right class counts. For the Euclidean
        #    spread, the children's mean positions first (eu[jj, k]: means l/r, D l/r, valid)
        best_g = -1.0
        best_k = -1
        for k in range(T):
            nl = 0
            for c in range(K):
                lr[0, c] = lc[jj, c, k]
                lr[1, c] = tot[c] - lr[0, c]
                nl += lr[0, c]
            if euclid:
                for c in range(7):
                    eu[jj, k, c] = 0.0
            if nl < min_samples or m - nl < min_samples:
                continue
            if obj == 0:
                g = parent - _nh(lr, 0, K, nlogn) - _nh(lr, 1, K, nlogn)
            else:
                nvl = lr[0, 1]
                nvr = lr[1, 1]
                l0, l1, l2 = ls[jj, 0, k], ls[jj, 1, k], ls[jj, 2, k]
                if euclid:
                    eu[jj, k, 6] = 1.0
                    eu[jj, k, 0] = l0 / nvl if nvl > 0 else 0.0
                    eu[jj, k, 1] = l1 / nvl if nvl > 0 else 0.0
                    eu[jj, k, 2] = (tsum[0] - l0) / nvr if nvr > 0 else 0.0
                    eu[jj, k, 3] = (tsum[1] - l1) / nvr if nvr > 0 else 0.0
                    continue
                g = parent - _sse(nvl, l0, l1, l2) - _sse(nvr, tsum[0] - l0, tsum[1] - l1, tsum[2] - l2)
            if g > best_g:
                best_g = g
                best_k = k
        cgain[jj] = best_g
        cthr[jj] = 0.0
        if best_k >= 0:
            cthr[jj] = thr[jj, best_k]
    if euclid:
        # Eq. 4 as written: sum of Euclidean distances to each child's mean, per threshold, in a
        # second blocked pass over the visible samples
        for i0 in range(s, e, B):
            i1 = min(e, i0 + B)
            for a0 in range(0, nj, SUB):
                a1 = min(nj, a0 + SUB)
                _responses(X, img, frames, idx, i0, i1, ckind, cpar, a0, a1 - a0, outside, Rb)
                for jj in range(a0, a1):
                    for i in range(i0, i1):
                        if ys[i] != 1:
                            continue
                        f = Rb[i - i0, jj - a0]
                        pr, pc = ps[i, 0], ps[i, 1]
                        for k in range(T):
                            if f <= thr[jj, k]:
                                eu[jj, k, 4] += np.sqrt((pr - eu[jj, k, 0]) ** 2 + (pc - eu[jj, k, 1]) ** 2)
                            else:
                                eu[jj, k, 5] += np.sqrt((pr - eu[jj, k, 2]) ** 2 + (pc - eu[jj, k, 3]) ** 2)
        for jj in range(nj):
            best_g = -1.0
            best_k = -1
            for k in range(T):
                if eu[jj, k, 6] > 0.0:
                    g = parent - eu[jj, k, 4] - eu[jj, k, 5]
                    if g > best_g:
                        best_g = g
                        best_k = k
            cgain[jj] = best_g
            cthr[jj] = 0.0
            if best_k >= 0:
                cthr[jj] = thr[jj, best_k]


@kernel
def _partition(X, img, frames, idx, tmp, s, e, kd, pars, j, t, outside):
    """Stable in-place partition of idx[s:e] by test (kd, pars[j]) <= t; returns the left size."""
    nl = 0
    nr = 0
    for i in range(s, e):
        q = idx[i]
        if feature(X, img[q], frames, q, kd, pars, j, outside) <= t:
            idx[s + nl] = q
            nl += 1
        else:
            tmp[nr] = q
            nr += 1
    for i in range(nr):
        idx[s + nl + i] = tmp[i]
    return nl


@njit(cache=True)
def _work_item(it, it_node, it_j0, it_gain, it_thr, it_kind, it_par, chunk, n_tests, Ts, task, spread, objs,
               X, img, frames, ys, ps, idx, lv_s, lv_e, tpos, K, min_samples, kind_cdf, lo, hi, outside, seed,
               lv_node, nlogn, parents, tots, tsums):
    """One (node, chunk of tests) work item of a level: buffers, search, the chunk's best test."""
    a = it_node[it]
    j0 = it_j0[it]
    nj = min(chunk, n_tests - j0)
    T = Ts[a]
    euclid = task == 1 and spread == 1 and objs[a] == 1
    ckind = np.empty(nj, np.int8)
    cpar = np.empty((nj, 5))
    cgain = np.empty(nj)
    cthr = np.empty(nj)
    Rb = np.empty((BLOCK, min(nj, SUB_CHUNK)))
    tb = np.empty((nj, T))
    lcb = np.empty((nj, K, T), np.int32)
    lsb = np.empty((nj, 3, T))
    lrb = np.empty((2, K), np.int64)
    eb = np.empty((nj if euclid else 0, T, 7))
    _search(j0, nj, X, img, frames, ys, ps, idx, lv_s[a], lv_e[a], tpos[a, :T], K, objs[a], spread,
            min_samples, kind_cdf, lo, hi, outside, seed, lv_node[a], nlogn, parents[a], tots[a],
            tsums[a], ckind, cpar, cgain, cthr, Rb, tb, lcb, lsb, lrb, eb)
    b = 0
    for jj in range(1, nj):
        if cgain[jj] > cgain[b]:
            b = jj
    it_gain[it] = cgain[b]
    it_thr[it] = cthr[b]
    it_kind[it] = ckind[b]
    for c in range(5):
        it_par[it, c] = cpar[b, c]


@njit(parallel=True, cache=True)
def _search_level(n_items, it_node, it_j0, it_gain, it_thr, it_kind, it_par, chunk, n_tests, Ts, task, spread,
                  objs, X, img, frames, ys, ps, idx, lv_s, lv_e, tpos, K, min_samples, kind_cdf, lo, hi,
                  outside, seed, lv_node, nlogn, parents, tots, tsums):
    """All work items of a level in one parallel loop (its own function: numba's parfor lowering
    mishandles arrays that the enclosing loop reassigns)."""
    for it in prange(n_items):
        _work_item(it, it_node, it_j0, it_gain, it_thr, it_kind, it_par, chunk, n_tests, Ts, task, spread,
                   objs, X, img, frames, ys, ps, idx, lv_s, lv_e, tpos, K, min_samples, kind_cdf, lo, hi,
                   outside, seed, lv_node, nlogn, parents, tots, tsums)


@njit(cache=True)
def _grow(X, img, frames, y, K, pos, task, spread, idx_in, n_tests, n_thr, min_samples, max_depth,
          kind_cdf, lo, hi, outside, seed, regression_p, chunk):
    """Grow a tree level by level: all (node, chunk of tests) work items of a level run in one
    parallel loop, so a deep level of many small nodes costs one thread synchronisation, not one
    per node (which, on a busy machine, costs more than the search)."""
    n = idx_in.shape[0]
    idx = idx_in.copy()
    tmp = np.empty(n, np.int64)
    cap = 2 * n + 1
    kind = np.full(cap, -1, np.int8)
    par = np.zeros((cap, 5))
    thr = np.zeros(cap)
    left = np.full(cap, -1, np.int32)
    right = np.full(cap, -1, np.int32)
    depth = np.zeros(cap, np.int32)
    obj_rec = np.full(cap, -1, np.int8)
    counts = np.zeros((cap, K), np.int32)
    vstart = np.zeros(cap, np.int64)
    vcount = np.zeros(cap, np.int32)
    votes = np.zeros((n, 2), np.float32)
    nvotes = 0
    nlogn = np.zeros(n + 1)
    for i in range(2, n + 1):
        nlogn[i] = i * np.log(i)
    ys = np.zeros(n, np.int64)
    ps = np.zeros((n, 2))
    lv_node = np.zeros(1, np.int64)
    lv_s = np.zeros(1, np.int64)
    lv_e = np.full(1, n, np.int64)
    n_nodes = 1
    n_chunk = (n_tests + chunk - 1) // chunk
    while lv_node.shape[0] > 0:
        L = lv_node.shape[0]
        # the class and position at every idx position (partitions only permute within nodes)
        for i in range(n):
            ys[i] = y[idx[i]]
            if task == 1:
                ps[i, 0] = pos[idx[i], 0]
                ps[i, 1] = pos[idx[i], 1]
        split = np.zeros(L, np.bool_)
        objs = np.zeros(L, np.int64)
        parents = np.zeros(L)
        Ts = np.zeros(L, np.int64)
        tots = np.zeros((L, K), np.int64)
        tsums = np.zeros((L, 3))
        tpos = np.zeros((L, max(n_thr, 1)), np.int64)
        for a in range(L):
            nd, s, e = lv_node[a], lv_s[a], lv_e[a]
            m = e - s
            for i in range(s, e):
                counts[nd, ys[i]] += 1
            n_present = 0
            for c in range(K):
                tots[a, c] = counts[nd, c]
                if counts[nd, c] > 0:
                    n_present += 1
            leaf = m < 2 * min_samples or (max_depth >= 0 and depth[nd] >= max_depth)
            obj = 0
            if task == 0:
                if n_present <= 1:
                    leaf = True
            else:
                nv = counts[nd, 1]
                pure = n_present <= 1
                if pure and nv < 2:
                    leaf = True
                rs = stream(seed, nd, n_tests + 1)
                rs, u = uniform(rs)
                if (u < regression_p and nv >= 2) or pure:
                    obj = 1
            if leaf:
                continue
            split[a] = True
            objs[a] = obj
            if obj == 0:
                parents[a] = _nh(tots, a, K, nlogn)
            else:
                nvis = counts[nd, 1]
                for i in range(s, e):
                    if ys[i] == 1:
                        tsums[a, 0] += ps[i, 0]
                        tsums[a, 1] += ps[i, 1]
                        tsums[a, 2] += ps[i, 0] * ps[i, 0] + ps[i, 1] * ps[i, 1]
                if spread == 0:
                    parents[a] = _sse(nvis, tsums[a, 0], tsums[a, 1], tsums[a, 2])
                else:
                    mr, mc = tsums[a, 0] / nvis, tsums[a, 1] / nvis
                    for i in range(s, e):
                        if ys[i] == 1:
                            parents[a] += np.sqrt((ps[i, 0] - mr) ** 2 + (ps[i, 1] - mc) ** 2)
            # candidate thresholds: responses of n_thr random samples of the node (the same
            # samples for all its tests), or in a node of at most n_thr samples of all of them
            if m > n_thr:
                ts = stream(seed, nd, n_tests + 2)
                for k in range(n_thr):
                    ts, u = uniform(ts)
                    tpos[a, k] = s + int(u * m)
                Ts[a] = n_thr
            else:
                for k in range(m):
                    tpos[a, k] = s + k
                Ts[a] = m
        # work items: (node, chunk of tests), in node order then test order
        n_items = 0
        for a in range(L):
            if split[a]:
                n_items += n_chunk
        it_node = np.zeros(n_items, np.int64)
        it_j0 = np.zeros(n_items, np.int64)
        w = 0
        for a in range(L):
            if split[a]:
                for ch in range(n_chunk):
                    it_node[w] = a
                    it_j0[w] = ch * chunk
                    w += 1
        it_gain = np.full(n_items, -1.0)
        it_thr = np.zeros(n_items)
        it_kind = np.zeros(n_items, np.int8)
        it_par = np.zeros((n_items, 5))
        _search_level(n_items, it_node, it_j0, it_gain, it_thr, it_kind, it_par, chunk, n_tests, Ts, task, spread,
                      objs, X, img, frames, ys, ps, idx, lv_s, lv_e, tpos, K, min_samples, kind_cdf, lo, hi,
                      outside, seed, lv_node, nlogn, parents, tots, tsums)
        # the best test of each node (the first among equals), its split, the next level
        nx_node = np.zeros(2 * L, np.int64)
        nx_s = np.zeros(2 * L, np.int64)
        nx_e = np.zeros(2 * L, np.int64)
        n_next = 0
        w = 0
        for a in range(L):
            nd, s, e = lv_node[a], lv_s[a], lv_e[a]
            leaf = not split[a]
            if split[a]:
                best = w
                for r in range(w, w + n_chunk):
                    if it_gain[r] > it_gain[best]:
                        best = r
                w += n_chunk
                if it_gain[best] <= _EPS * max(1.0, abs(parents[a])):
                    leaf = True
                else:
                    nl = _partition(X, img, frames, idx, tmp, s, e, it_kind[best], it_par, best, it_thr[best],
                                    outside)
                    kind[nd] = it_kind[best]
                    for c in range(5):
                        par[nd, c] = it_par[best, c]
                    thr[nd] = it_thr[best]
                    obj_rec[nd] = objs[a]
                    cl, cr = n_nodes, n_nodes + 1
                    n_nodes += 2
                    left[nd], right[nd] = cl, cr
                    depth[cl] = depth[nd] + 1
                    depth[cr] = depth[nd] + 1
                    nx_node[n_next], nx_s[n_next], nx_e[n_next] = cl, s, s + nl
                    nx_node[n_next + 1], nx_s[n_next + 1], nx_e[n_next + 1] = cr, s + nl, e
                    n_next += 2
            if leaf:
                vstart[nd] = nvotes
                if task == 1:
                    for i in range(s, e):
                        if ys[i] == 1:
                            votes[nvotes, 0] = ps[i, 0]
                            votes[nvotes, 1] = ps[i, 1]
                            nvotes += 1
                vcount[nd] = nvotes - vstart[nd]
        lv_node = nx_node[:n_next].copy()
        lv_s = nx_s[:n_next].copy()
        lv_e = nx_e[:n_next].copy()
    nn = n_nodes
    return (kind[:nn].copy(), par[:nn].copy(), thr[:nn].copy(), left[:nn].copy(), right[:nn].copy(),
            depth[:nn].copy(), obj_rec[:nn].copy(), counts[:nn].copy(), vstart[:nn].copy(),
            vcount[:nn].copy(), votes[:nvotes].copy())


@njit(cache=True)
def _node_candidates(seed, node, n_tests, n_thr, m, kind_cdf, lo, hi):
    kinds = np.empty(n_tests, np.int8)
    pars = np.empty((n_tests, 5))
    for j in range(n_tests):
        st = stream(seed, node, j)
        st, kd = random_test(st, kind_cdf, lo, hi, pars, j)
        kinds[j] = kd
    if m > n_thr:
        tpos = np.empty(n_thr, np.int64)
        ts = stream(seed, node, n_tests + 2)
        for k in range(n_thr):
            ts, u = uniform(ts)
            tpos[k] = int(u * m)
    else:
        tpos = np.arange(m)
    return kinds, pars, tpos


def node_candidates(tree_seed: int, node: int, m: int, *, tests: int, thresholds: int, kind_cdf, offset_lo: float,
                    offset_hi: float):
    """The candidate tests (kinds, params) and threshold-sample positions (0..m-1, in the node's
    sample order) that node `node` of a tree with `tree_seed` draws when it holds m samples:
    for checking a tree against a brute-force search, and for analysis."""
    return _node_candidates(np.uint64(int(tree_seed) & 0xFFFFFFFFFFFFFFFF), int(node), int(tests), int(thresholds),
                            int(m), np.asarray(kind_cdf, np.float64), float(offset_lo), float(offset_hi))


TREE_ARRAYS = ("kind", "par", "thr", "left", "right", "depth", "objective", "counts", "vote_start",
               "vote_count", "votes")


def grow_tree(X, img, frames, y, idx, *, n_classes: int, tests: int, thresholds: int, min_samples: int,
              max_depth: int | None, kind_cdf: np.ndarray, offset_lo: float, offset_hi: float,
              outside: np.ndarray, seed: int, task: int = CLASSIFY, positions=None,
              spread: str = "squared", regression_p: float = 0.0) -> dict:
    """Grow one tree on samples idx (validated inputs; see forest.Forest.fit). Flat arrays:
    kind (-1 leaf), par, thr, left/right child, depth, objective, counts (class histogram of every
    node), and per node a slice (vote_start, vote_count) of votes (Hough: positions of the visible
    training samples at the leaf). positions, spread and regression_p are for Hough trees only."""
    if spread not in SPREADS:
        raise ValueError(f"spread must be one of {SPREADS}, got {spread!r}")
    pos = np.zeros((1, 2), np.float32) if positions is None else np.ascontiguousarray(positions, np.float32)
    out = _grow(X, img, frames, y, int(n_classes), pos, int(task), SPREADS.index(spread),
                np.ascontiguousarray(idx, np.int64), int(tests), int(thresholds), int(min_samples),
                -1 if max_depth is None else int(max_depth), kind_cdf, float(offset_lo), float(offset_hi),
                outside, np.uint64(int(seed) & 0xFFFFFFFFFFFFFFFF), float(regression_p), TEST_CHUNK)
    return dict(zip(TREE_ARRAYS, out))
