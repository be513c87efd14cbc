"""Benchmarks of every layer, in one place above what they measure (``python -m wmpc_fmi.bench`` runs them all,
``make bench``; each module also runs on its own with ``python -m wmpc_fmi.bench.<name>``).

Nothing below this package imports it: a benchmark may use the simulator, the learners and the exports, but
the controller, the simulator and the policies never depend on their benchmarks.
"""
