"""The drift's compiled path readers (the production twins of :mod:`possearch.world.drift`'s
NumPy forms; :func:`possearch.reference.particles.leeway_position` is their oracle)."""

from __future__ import annotations

import numpy as np

from possearch._jit import njit


@njit(cache=True)
def leeway_at(t0, x0, v, cw, jibes, t):
    """``x0 + v (t - t0) + cw S(t)`` per path, ``S`` the signed time on the initial side
    (each jibe before ``t`` flips the side; ``jibes`` increasing per row, +inf padded)."""
    n = x0.shape[0]
    k = jibes.shape[1]
    out = np.empty((n, 2))
    dt = t - t0
    for i in range(n):
        s = 0.0
        last = t0
        sign = 1.0
        for j in range(k):
            tj = jibes[i, j]
            if tj >= t:
                break
            if tj > last:
                s += sign * (tj - last)
                last = tj
            sign = -sign
        if t > last:
            s += sign * (t - last)
        out[i, 0] = x0[i, 0] + v[i, 0] * dt + cw[i, 0] * s
        out[i, 1] = x0[i, 1] + v[i, 1] * dt + cw[i, 1] * s
    return out
