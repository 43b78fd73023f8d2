"""Transfer methods shipped with h2g-bench (imported as ``h2g_bench.methods``).

One sub-package per method; pieces several methods share live in ``common/``. Every method is
registered by name (see :mod:`h2g_bench.registry`).
"""
