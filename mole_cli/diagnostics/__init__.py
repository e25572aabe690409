"""Measurements about the tasks and models, not part of any pipeline stage (``python -m mole_cli.diagnostics.NAME``)."""
