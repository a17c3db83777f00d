"""Compiled search drivers of the planners: lookahead-N and UCT (SPEC §10.7).

The drivers walk action sequences; what a scan of a sequence does to a belief is the
belief's business, asked through its public compiled face (:mod:`possearch.belief.compiled`:
``seq_scan`` / ``seq_undo`` for the exact search, ``tree_scan`` for the tree, ``exact_bound``
and ``exact_mode`` for the Bayes bound). A belief with kernels of its own adds overloads of
those, and these drivers serve it unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from possearch._jit import njit
from possearch._splitmix import next_uniform
from possearch.belief.compiled import (
    SequenceWork,
    chain_undo,
    exact_bound,
    exact_mode,
    seq_scan,
    seq_undo,
    tree_scan,
)
from possearch.world._geometry import buffers, gather
from possearch.world.airspace import action_clear


@njit(cache=True)
def box_bound(g, w, depth_applied, u_root, integral, x, y, reach):
    """Any uncertainty-decreasing reward: the remaining scans can remove at most the
    uncertainty of the cells they can reach, each at most 1 (a hypothesised update may have
    raised a cell the sequence has scanned): the cells lie in the box of half-side ``reach``
    about ``(x, y)``; summed in O(1) from the integral image of the map before the sequence,
    plus ``1 - u`` for the cells the sequence has scanned."""
    s = g.cell_m
    i0 = max(0, int(math.floor((x - reach) / s)))
    i1 = min(g.nx, int(math.ceil((x + reach) / s)))
    j0 = max(0, int(math.floor((y - reach) / s)))
    j1 = min(g.ny, int(math.ceil((y + reach) / s)))
    if i1 <= i0 or j1 <= j0:
        return 0.0
    total = integral[j1, i1] - integral[j0, i1] - integral[j1, i0] + integral[j0, i0]
    for level in range(depth_applied):
        for j in range(w.size[level]):
            c = w.cells[level, j]
            if w.mark[c]:
                continue
            cx = c % g.nx
            cy = c // g.nx
            if i0 <= cx < i1 and j0 <= cy < j1:
                w.mark[c] = True
                total += 1.0 - u_root[c]
    for level in range(depth_applied):
        for j in range(w.size[level]):
            w.mark[w.cells[level, j]] = False
    return total


@njit(cache=True)
def sequence_scores(form, ta, tb, tt, state, g, radius, alt, ex, ey, eth, order, half, chord,
                    width, height, depth, discount, prune, tol, u_root, integral, sub_half,
                    sub_chord, n_sub, edges):  # fmt: skip
    """Best score of the sequences of ``depth`` actions under each first action (SPEC §10.7).

    ``ex, ey, eth``: the end poses of the first actions; ``order``: the admissible first
    actions, in the order to explore them (best single scan first: a good incumbent early).
    Later actions need their end pose inside the ``width x height`` rectangle and their
    flyable polyline clear of the no-fly zones' ``edges`` (SPEC §11.3; ``sub_half``,
    ``sub_chord``, ``n_sub``: :attr:`possearch.world.airspace.Airspace.offsets`). ``prune``: 0
    none, 1 :func:`exact_bound` (Bayes, exact reward), 2 :func:`box_bound`. A subtree is cut
    only when its bound is below the best score so far less the tie band, so each first
    action's best survives whenever it is within the band of the optimum. Returns (best per
    first action, -inf where none; summed gains, not divided by n_active), nodes scored,
    leaves scored, subtrees cut.
    """
    n_act = half.shape[0]
    cells0, _ = buffers(g, radius)
    kk = cells0.shape[0]
    rows = state.shape[0]
    exact = exact_mode(form)
    slots = depth * kk if exact else 1
    w = SequenceWork(
        np.empty((depth, kk), dtype=np.int64),
        np.empty((depth, kk)),
        np.zeros(depth, dtype=np.int64),
        np.empty((depth, rows, kk)) if not exact else np.empty((1, 1, 1)),
        np.full(state.shape[1], -1, dtype=np.int64),
        np.empty(slots, dtype=np.int64),
        np.zeros(slots, dtype=np.int64),
        np.empty((slots, (1 << depth) - 1)),
        np.empty((slots, (1 << depth) - 1)),
        np.empty((slots, depth + 1)),
        np.zeros(depth + 1, dtype=np.int64),
        np.zeros(state.shape[1], dtype=np.bool_),
    )
    best = np.full(n_act, -math.inf)
    zones = edges.shape[0] > 0
    cmax = 0.0
    for a in range(n_act):
        cmax = max(cmax, chord[a])
    inc = -math.inf
    nodes = 0
    leaves = 0
    cut = 0
    px = np.empty(depth)
    py = np.empty(depth)
    pth = np.empty(depth)
    ps = np.empty(depth)
    nxt = np.zeros(depth + 1, dtype=np.int64)
    weight = np.empty(depth)
    for j in range(depth):
        weight[j] = discount**j
    for a0 in order:
        px[0] = ex[a0]
        py[0] = ey[a0]
        pth[0] = eth[a0]
        w.size[0] = gather(px[0], py[0], g, radius, alt, w.cells[0], w.ranges[0])
        nodes += 1
        if depth == 1:
            v = seq_scan(form, ta, tb, tt, state, w, 0, False)
            leaves += 1
            best[a0] = max(best[a0], v)
            inc = max(inc, v)
            continue
        ps[0] = seq_scan(form, ta, tb, tt, state, w, 0, True)
        nxt[1] = 0
        lv = 1  # the level whose actions are being tried (its parent is at lv - 1)
        while lv >= 1:
            if nxt[lv] == n_act:
                seq_undo(form, state, w, lv - 1)
                lv -= 1
                continue
            a = nxt[lv]
            nxt[lv] += 1
            x = px[lv - 1] + chord[a] * math.cos(pth[lv - 1] + half[a])
            y = py[lv - 1] + chord[a] * math.sin(pth[lv - 1] + half[a])
            if not (0.0 <= x <= width and 0.0 <= y <= height):
                continue
            if zones and not action_clear(px[lv - 1], py[lv - 1], pth[lv - 1], a, sub_half,
                                          sub_chord, n_sub, edges):  # fmt: skip
                continue
            w.size[lv] = gather(x, y, g, radius, alt, w.cells[lv], w.ranges[lv])
            nodes += 1
            if lv == depth - 1:
                v = ps[lv - 1] + weight[lv] * seq_scan(form, ta, tb, tt, state, w, lv, False)
                leaves += 1
                if v > best[a0]:
                    best[a0] = v
                if v > inc:
                    inc = v
                continue
            s = ps[lv - 1] + weight[lv] * seq_scan(form, ta, tb, tt, state, w, lv, True)
            if prune > 0 and inc > -math.inf:
                ub = s
                remaining = depth - 1 - lv
                if prune == 1:
                    for k in range(1, remaining + 1):
                        b = exact_bound(form, ta, tb, tt, state, g, radius, alt, x, y, k * cmax)
                        ub += weight[lv + k] * b
                else:
                    reach = remaining * cmax + radius + g.cell_m
                    top = max(weight[lv + 1], weight[depth - 1])
                    ub += top * box_bound(g, w, lv + 1, u_root, integral, x, y, reach)
                ub += 1e-9 * abs(ub) + 1e-12  # rounding of the sums
                if ub < inc - tol * abs(inc):
                    cut += 1
                    seq_undo(form, state, w, lv)
                    continue
            px[lv] = x
            py[lv] = y
            pth[lv] = pth[lv - 1] + 2.0 * half[a]
            ps[lv] = s
            nxt[lv + 1] = 0
            lv += 1
    return best, nodes, leaves, cut


@njit(cache=True)
def tree_work(state, g, radius, depth):
    """Scratch of the tree search: the chain's buffers (every level saved)."""
    cells0, _ = buffers(g, radius)
    kk = cells0.shape[0]
    return SequenceWork(
        np.empty((depth, kk), dtype=np.int64),
        np.empty((depth, kk)),
        np.zeros(depth, dtype=np.int64),
        np.empty((depth, state.shape[0], kk)),
        np.empty(1, dtype=np.int64),
        np.empty(1, dtype=np.int64),
        np.empty(1, dtype=np.int64),
        np.empty((1, 1)),
        np.empty((1, 1)),
        np.empty((1, 1)),
        np.zeros(1, dtype=np.int64),
        np.empty(1, dtype=np.bool_),
    )


@njit(cache=True)
def sampled_returns(form, ta, tb, tt, state, g, radius, alt, xs, ys, discount, samples, seed):
    """The tree's return ``sum_j gamma^j R_j`` of the fixed scan poses ``(xs[j], ys[j])``,
    ``samples`` times on one stream (tests: their mean is the exact joint reward)."""
    depth = xs.shape[0]
    w = tree_work(state, g, radius, depth)
    rs = np.array([np.uint64(seed)])
    out = np.empty(samples)
    for i in range(samples):
        total = 0.0
        for lv in range(depth):
            w.size[lv] = gather(xs[lv], ys[lv], g, radius, alt, w.cells[lv], w.ranges[lv])
            total += discount**lv * tree_scan(form, ta, tb, tt, state, w, lv, lv < depth - 1, rs)
        for lv in range(depth - 2, -1, -1):
            chain_undo(state, w, lv)
        out[i] = total
    return out


@njit(cache=True)
def tree_search(form, ta, tb, tt, state, g, radius, alt, x0, y0, th0, ex, ey, eth, admissible,
                half, chord, width, height, depth, discount, iterations, exploration, scale,
                seed, sub_half, sub_chord, n_sub, edges):  # fmt: skip
    """UCT over sequences of up to ``depth`` actions (SPEC §10.7), ``iterations`` times.

    Each iteration descends from the root: the first untried action of a node (in action
    order; the root's must be ``admissible``, later ones end inside the rectangle with
    their polyline clear of the no-fly zones' ``edges``, as the rollout's) is
    expanded, else the child of largest ``Q / scale + exploration sqrt(ln N / n)`` (first
    on ties); then uniform random actions to the depth; every scan scores its gain and
    advances the state (hypothesis chain, or a sampled outcome for exact Bayes) and the
    state is restored at the end. Returns (the root child of most visits, ties to the larger
    mean, then the lower index; -1 if none), scans scored, nodes, the root children's
    visits and mean returns (summed gains, not divided by n_active).
    """
    n_act = half.shape[0]
    cap = iterations + 1
    child = np.full((cap, n_act), -1, dtype=np.int64)
    tried = np.zeros(cap, dtype=np.int64)
    visits = np.zeros(cap, dtype=np.int64)
    value = np.zeros(cap)
    px = np.empty(cap)
    py = np.empty(cap)
    pth = np.empty(cap)
    px[0] = x0
    py[0] = y0
    pth[0] = th0
    n_nodes = 1
    path = np.zeros(depth + 1, dtype=np.int64)
    gains = np.zeros(depth)
    ok = np.empty(n_act, dtype=np.int64)  # the rollout's actions that stay inside
    w = tree_work(state, g, radius, depth)
    rs = np.array([np.uint64(seed)])
    zones = edges.shape[0] > 0
    scans = 0
    for _ in range(iterations):
        node = 0
        lv = 0  # scans taken so far on this iteration
        while lv < depth:
            a = tried[node]
            while a < n_act:
                if node == 0:
                    if admissible[a]:
                        break
                else:
                    x = px[node] + chord[a] * math.cos(pth[node] + half[a])
                    y = py[node] + chord[a] * math.sin(pth[node] + half[a])
                    if 0.0 <= x <= width and 0.0 <= y <= height:
                        if not zones or action_clear(px[node], py[node], pth[node], a, sub_half,
                                                     sub_chord, n_sub, edges):  # fmt: skip
                            break
                a += 1
            if a < n_act:  # expand
                tried[node] = a + 1
                k = n_nodes
                n_nodes += 1
                child[node, a] = k
                if node == 0:
                    px[k], py[k], pth[k] = ex[a], ey[a], eth[a]
                else:
                    px[k] = px[node] + chord[a] * math.cos(pth[node] + half[a])
                    py[k] = py[node] + chord[a] * math.sin(pth[node] + half[a])
                    pth[k] = pth[node] + 2.0 * half[a]
                node = k
            else:
                tried[node] = n_act
                best = -1
                top = -math.inf
                log_n = math.log(max(visits[node], 1))
                for b in range(n_act):
                    k = child[node, b]
                    if k < 0:
                        continue
                    u = value[k] / visits[k] / scale + exploration * math.sqrt(log_n / visits[k])
                    if u > top:
                        top = u
                        best = k
                if best < 0:
                    break  # a dead end: no action keeps the drone inside
                node = best
            path[lv + 1] = node
            w.size[lv] = gather(px[node], py[node], g, radius, alt, w.cells[lv], w.ranges[lv])
            gains[lv] = tree_scan(form, ta, tb, tt, state, w, lv, lv < depth - 1, rs)
            scans += 1
            lv += 1
            if a < n_act:
                break  # one expansion per iteration, then the rollout
        in_tree = lv
        x, y, th = px[node], py[node], pth[node]
        while lv < depth:  # rollout: uniform over the actions that stay inside
            n_ok = 0
            for b in range(n_act):
                xb = x + chord[b] * math.cos(th + half[b])
                yb = y + chord[b] * math.sin(th + half[b])
                if 0.0 <= xb <= width and 0.0 <= yb <= height:
                    if zones and not action_clear(x, y, th, b, sub_half, sub_chord, n_sub, edges):
                        continue
                    ok[n_ok] = b
                    n_ok += 1
            if n_ok == 0:
                break
            b = ok[min(int(next_uniform(rs) * n_ok), n_ok - 1)]
            x, y = x + chord[b] * math.cos(th + half[b]), y + chord[b] * math.sin(th + half[b])
            th = th + 2.0 * half[b]
            w.size[lv] = gather(x, y, g, radius, alt, w.cells[lv], w.ranges[lv])
            gains[lv] = tree_scan(form, ta, tb, tt, state, w, lv, lv < depth - 1, rs)
            scans += 1
            lv += 1
        ret = 0.0
        for j in range(lv - 1, -1, -1):
            ret = gains[j] + discount * ret
            if j < in_tree:
                visits[path[j + 1]] += 1
                value[path[j + 1]] += ret
        visits[0] += 1
        for j in range(min(lv, depth - 1) - 1, -1, -1):
            chain_undo(state, w, j)
    root_visits = np.zeros(n_act, dtype=np.int64)
    root_mean = np.full(n_act, -math.inf)
    choice = -1
    for a in range(n_act):
        k = child[0, a]
        if k < 0 or visits[k] == 0:
            continue
        root_visits[a] = visits[k]
        root_mean[a] = value[k] / visits[k]
        if (
            choice < 0
            or root_visits[a] > root_visits[choice]
            or (root_visits[a] == root_visits[choice] and root_mean[a] > root_mean[choice])
        ):
            choice = a
    return choice, scans, n_nodes, root_visits, root_mean
