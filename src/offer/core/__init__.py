"""The algorithm: Algs. 1-5 of the paper and the evaluation, in pure JAX (no files, no printing).

Imports nothing above itself: not the task catalogue, the experiment tooling, the studies or the
command line (``tests/test_layers.py`` checks it).
"""
