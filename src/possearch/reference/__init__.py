"""Oracles: NumPy references, brute-force searches and naive geometry that tests compare with.

Nothing in possearch's production paths imports this package (``tests/test_core.py``
checks). Each function names what it is the oracle of:

- :mod:`~possearch.reference.beliefs` -- a belief's rewards and updates on its NumPy
  functions (the compiled kernels' oracle), the information summed afresh;
- :mod:`~possearch.reference.planning` -- the lookahead rule by scoring every sequence;
- :mod:`~possearch.reference.sensor` -- the simulator's scan in NumPy;
- :mod:`~possearch.reference.geometry` -- the sensing area over every cell;
- :mod:`~possearch.reference.metrics` -- OSPA over every assignment.
"""
