"""The random streams of a run (SPEC §7.1, §10.2). A leaf module.

Run ``i`` of seed ``S`` draws

- its targets from ``SeedSequence(S, spawn_key=(i, 0))``: the same for every method
  (common random numbers);
- its sensing (detections, noise, false alarms) from ``SeedSequence(S, spawn_key=(i, 1,
  crc32(method)))``;
- its start jitter from ``SeedSequence(S, spawn_key=(i, 2))``: the same for every method;
- its planner's choices from ``SeedSequence(S, spawn_key=(i, 3, crc32(method)))``;
- a particle belief's sample paths and resampling from ``SeedSequence(S, spawn_key=(i, 4))``:
  the same for every method (``bayes-drift`` and ``bayes-static`` draw the same ensemble).

In a fleet, drone 0 senses from the stream above and drone d > 0 from ``(i, 1,
crc32(method), d)``: each drone's detections and false alarms are its own stream, so what
one drone sees does not depend on how many cells another drone's scans drew.

``method`` is the canonical method name (``bayes-true``, not ``bayes-true:greedy``), so a
0.1 name keeps its streams. A result depends only on (config, seed, method, run), never on
the number of workers or the order in which runs finish.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np


def method_code(method: str) -> int:
    """The 32-bit code of a method name in the stream keys."""
    return zlib.crc32(method.encode("utf-8"))


@dataclass
class Streams:
    """The four generators of one (run, method); ``sensing`` is drone 0's."""

    targets: np.random.Generator
    sensing: np.random.Generator
    jitter: np.random.Generator
    planner: np.random.Generator
    #: a particle belief's own draws (SPEC §12.3): the same for every method
    belief: np.random.Generator | None = None


def streams(seed: int, run: int, method: str) -> Streams:
    code = method_code(method)

    def gen(*key: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))

    return Streams(gen(run, 0), gen(run, 1, code), gen(run, 2), gen(run, 3, code), gen(run, 4))


def drone_sensing(seed: int, run: int, method: str, drone: int) -> np.random.Generator:
    """The sensing stream of drone ``drone`` > 0 of a fleet (drone 0: ``streams().sensing``)."""
    key = (run, 1, method_code(method), drone)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
