"""``python -m dreamplan`` is the ``dreamplan`` command."""

from .cli import main

main()
