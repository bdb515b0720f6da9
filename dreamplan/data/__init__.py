"""Demonstration data: sharded storage (shards) and dataset statistics (stats). The
collection that records demonstrations runs episodes, so it sits above execution, in
:mod:`dreamplan.execution.collect`."""
