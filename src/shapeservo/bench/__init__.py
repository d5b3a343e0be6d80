"""The benchmark: many episodes over targets, seeds, controllers and disturbance scenarios.

- :mod:`.driver`: :func:`~.driver.run_bench`, plan the episodes, run them, write the tables;
- :mod:`.config`: :class:`~.config.BenchConfig` and the seed/target syntax;
- :mod:`.worker`: one benchmark episode in a worker process (never raises);
- :mod:`.executors`: the local process pool and Ray;
- :mod:`.metrics`: per-episode metrics, the summary table, the convergence figure;
- :mod:`.store`: the resumable ``episodes.jsonl`` store;
- :mod:`.timing`: the per-step micro timing of the controllers;
- :mod:`.robustness`: the robustness sweep (one bench per disturbance);
- :mod:`.cli`: the ``shapeservo bench`` subcommand.
"""
