"""The models shipped with dreamplan, installed as the data package ``dreamplan_models``.

Each subdirectory is a model made by ``dreamplan export`` (ONNX graphs, torch weights,
``manifest.json`` with checksums). Nothing here is Python but this file; find a model
with :func:`dreamplan.planner.planner.default_model_dir`.
"""
