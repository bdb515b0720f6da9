"""``python -m dreamplan`` is the ``dreamplan`` command."""

from dreamplan.cli import main

main()
