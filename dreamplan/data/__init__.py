"""Demonstration data: sharded storage (shards), resumable collection (collect) and
dataset statistics (stats)."""
