"""dreamplan's built-in controllers, registered through the ``dreamplan.controllers``
entry-point group exactly as a third-party plugin is."""

__all__: list[str] = []
