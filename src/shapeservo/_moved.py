"""Old module paths that still import: each is an alias of the module it moved to.

Issue 19 moved the benchmark, the episode assembly and the perf scripts into packages of
their own (``shapeservo.bench``, ``shapeservo.episode``, ``shapeservo.perf``). Code outside
the package (scripts, notebooks, branches written before the move) may still say
``import shapeservo.experiments.bench`` or ``from shapeservo.perception.perf_extract import
one_core``; this finder answers those names with the module at the new path (the same
object, so monkeypatching either name patches both). No file stays at the old path, so git
follows each move as a rename. Nothing inside ``shapeservo`` imports an old path (a test
holds that); the names are kept as strings, so the layer rule sees no import through them.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import ModuleType

#: old dotted path -> the module it moved to.
MOVED: dict[str, str] = {
    "shapeservo.experiments.bench": "shapeservo.bench.driver",
    "shapeservo.experiments.bench_config": "shapeservo.bench.config",
    "shapeservo.experiments.bench_episode": "shapeservo.bench.worker",
    "shapeservo.experiments.bench_exec": "shapeservo.bench.executors",
    "shapeservo.experiments.bench_metrics": "shapeservo.bench.metrics",
    "shapeservo.experiments.bench_store": "shapeservo.bench.store",
    "shapeservo.experiments.bench_timing": "shapeservo.bench.timing",
    "shapeservo.experiments.bench_cli": "shapeservo.bench.cli",
    "shapeservo.experiments.robustness": "shapeservo.bench.robustness",
    "shapeservo.experiments.episode": "shapeservo.episode.assemble",
    "shapeservo.experiments.episode_scenes": "shapeservo.episode.scenes",
    "shapeservo.experiments.sensing": "shapeservo.episode.sensing",
    "shapeservo.experiments.explore_cache": "shapeservo.episode.explore_cache",
    "shapeservo.experiments.run": "shapeservo.episode.run",
    "shapeservo.experiments.episode_perf": "shapeservo.perf.episode",
    "shapeservo.perception.perf_extract": "shapeservo.perf.perception",
    "shapeservo.perception.perf_frame": "shapeservo.perf.frame",
    "shapeservo.perception.perf_multi": "shapeservo.perf.multi",
    "shapeservo.perception.perf_scenes": "shapeservo.perf.scenes",
    "shapeservo.perception.cli": "shapeservo.experiments.perception_cli",
    "shapeservo.sim.world_perf": "shapeservo.perf.world",
    "shapeservo.control_perf": "shapeservo.perf.control",
    "shapeservo.stereo": "shapeservo.perception.stereo",
}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds an old path of :data:`MOVED`; loading it puts the new module under that name."""

    def find_spec(self, fullname: str, path: object = None, target: object = None):  # type: ignore[no-untyped-def]
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, self)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return None  # a placeholder; exec_module replaces it

    def exec_module(self, module: ModuleType) -> None:
        sys.modules[module.__name__] = importlib.import_module(MOVED[module.__name__])


def install() -> None:
    """Put the alias finder on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, _Alias) for f in sys.meta_path):
        sys.meta_path.insert(0, _Alias())
