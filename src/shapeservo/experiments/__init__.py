"""Experiments: the run configuration (``config``, ``scenario``, the generated reference
``config_doc``) and the ``run``/``config`` and perception subcommands (docs/architecture.md)."""
