"""The searches' own random stream: splitmix64 in compiled code (a leaf: everyone may import it).

A tree search draws its rollouts and sampled outcomes from this stream, seeded by one draw of
the planner's seeded NumPy stream per decision, never from numba's global generator.
"""

from __future__ import annotations

import numpy as np

from possearch._jit import njit


@njit(cache=True)
def next_uniform(rs):
    """A uniform in [0, 1) from the splitmix64 stream in ``rs[0]`` (advanced in place): the
    search's own stream, seeded by the planner's, never numba's global generator."""
    z = rs[0] + np.uint64(0x9E3779B97F4A7C15)
    rs[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)
