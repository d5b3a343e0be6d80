"""Experiments: run configuration, the ``run`` command, the benchmark harness."""
