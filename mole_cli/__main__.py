"""``python -m mole_cli``: the same as the ``mole`` command."""

from mole_cli.cli import main

main()
