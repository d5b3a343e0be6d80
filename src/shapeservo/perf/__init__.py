"""Performance measurements: the code of every ``shapeservo perf`` subcommand.

Each prints a table and optionally writes the same numbers to a JSON file:
:mod:`.control` (controller step), :mod:`.world` (simulator step and render),
:mod:`.perception` (centreline extraction from masks), :mod:`.frame` (whole RGB frames),
:mod:`.multi` (several cables), :mod:`.scenes` (RGB scene types), :mod:`.real` (labelled
real photographs through the user's path), :mod:`.episode` (where an
episode's time goes), all through one tail (:func:`.output.publish`). :data:`MEASUREMENTS`
names them for the CLI.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["MEASUREMENTS", "measurement"]

#: ``shapeservo perf WHAT`` (perception's variants by their flag) -> ``"module:function"``;
#: each function takes ``json_path`` and returns its numbers. The CLI reads its choices here.
MEASUREMENTS: dict[str, str] = {
    "control": "shapeservo.perf.control:perf_control",
    "world": "shapeservo.perf.world:perf_world",
    "perception": "shapeservo.perf.perception:perf_perception",
    "perception --scenes": "shapeservo.perf.scenes:perf_scenes",
    "perception --multi": "shapeservo.perf.multi:perf_multi",
    "perception --frame": "shapeservo.perf.frame:perf_frame",
    "perception --real": "shapeservo.perf.real:perf_real",
    "episode": "shapeservo.perf.episode:perf_episode",
}


def measurement(what: str, flags: tuple[str, ...] = ()) -> Callable[..., Any]:
    """The function of ``shapeservo perf what`` with the first of ``flags`` (e.g.
    ``"--multi"``) that names a variant of it (imported when asked for)."""
    key = next((f"{what} {f}" for f in flags if f"{what} {f}" in MEASUREMENTS), what)
    module, name = MEASUREMENTS[key].split(":")
    return getattr(importlib.import_module(module), name)
