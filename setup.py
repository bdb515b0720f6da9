"""Package discovery (the rest of the metadata is in pyproject.toml).

Every package under ``dreamplan/`` and ``plugins/`` is found automatically; the shipped
models in the top-level ``models/`` directory install as the data package
``dreamplan_models``, so a wheel carries them.
"""

from setuptools import find_packages, setup

plugins = find_packages("plugins")
setup(
    packages=find_packages(include=["dreamplan", "dreamplan.*"]) + plugins + ["dreamplan_models"],
    package_dir={"dreamplan_models": "models", **{p: "plugins/" + p.replace(".", "/") for p in plugins}},
    package_data={"dreamplan": ["py.typed", "planner/verdict_calibration.json", "language/xkcd_colours.json", "language/common_words.txt", "language/lexicon.json", "language/grammar.lark"], "dreamplan_models": ["*/*.onnx", "*/*.pt", "*/*.json"]},
    include_package_data=False,
)
