"""The compiled face of a belief: what compiled planners may call (SPEC §10.7).

A belief that has kernels returns a :class:`~possearch.belief.base.CompiledBelief` from
:meth:`~possearch.belief.base.GridBelief.compiled` (its parameter record, the record's
arrays and a copy of its state). Compiled code then uses only the functions below, each
dispatched on the record's type (numba overloads):

- :func:`pose_rewards` -- summed single-scan gains at candidate end poses;
- :func:`seq_scan` / :func:`seq_undo` -- the gain of one more scan of a sequence, with the
  state advanced (``apply``) and restored: the hypothesis chain, or Bayes' exact joint
  outcomes, in a :class:`SequenceWork` scratch;
- :func:`tree_scan` -- the same for a tree search: a sampled outcome per cell where the
  belief's reward is an expectation (``exact_mode``), else the hypothesis chain;
  :func:`chain_undo` restores it;
- :func:`exact_bound` -- an upper bound on what one scan within reach can add (0 for a
  belief without one), used only when the belief declares ``submodular``.

A new belief with kernels adds its parameter record and overloads of ``cell_gain``,
``cell_update``, ``cell_presence`` (and of the functions above where its sequence
behaviour differs) in its own kernel file; the drivers in :mod:`possearch.planning._search`
and :mod:`possearch.belief._kernels` need no change. possearch's numba cache is stamped by
every kernel file (:mod:`possearch._jit`), so drivers recompile when an overload changes.
"""

from __future__ import annotations

from possearch.belief._kernels import (
    SequenceWork,
    chain_undo,
    exact_bound,
    exact_mode,
    pose_rewards,
    seq_scan,
    seq_undo,
    tree_scan,
)

__all__ = [
    "SequenceWork",
    "chain_undo",
    "exact_bound",
    "exact_mode",
    "pose_rewards",
    "seq_scan",
    "seq_undo",
    "tree_scan",
]
