"""Performance measurements: the code of every ``shapeservo perf`` subcommand.

Each prints a table and optionally writes the same numbers to a JSON file:
:mod:`.control` (controller step), :mod:`.world` (simulator step and render),
:mod:`.perception` (centreline extraction from masks), :mod:`.frame` (whole RGB frames),
:mod:`.multi` (several cables), :mod:`.scenes` (RGB scene types), :mod:`.episode` (where an
episode's time goes).
"""
