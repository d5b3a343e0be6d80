"""The tail every ``shapeservo perf`` measurement shares: print its table, write its JSON."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from shapeservo.io import format_table, write_json

__all__ = ["publish"]


def publish(
    result: Mapping[str, Any],
    rows: Sequence[Mapping[str, Any]],
    *,
    title: str | None = None,
    notes: Sequence[str] = (),
    json_path: Path | None = None,
    say: Callable[[str], None] | None = print,
    floatfmt: str = ".3g",
    table_in_json: bool = False,
) -> str:
    """Print ``title``, ``rows`` as a markdown table and ``notes`` through ``say`` (nothing
    when ``say`` is ``None``); write ``result`` atomically to ``json_path`` when given (with
    the table as ``table_md`` when ``table_in_json``). Returns the table."""
    table = format_table(rows, floatfmt=floatfmt)
    if say is not None:
        for line in (*([title] if title else []), table, *notes):
            say(line)
    if json_path is not None:
        write_json(json_path, {**result, "table_md": table} if table_in_json else dict(result))
        if say is not None:
            say(f"wrote {json_path}")
    return table
