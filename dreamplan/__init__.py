"""dreamplan: interpretable plans from language for a tabletop robot."""

__version__ = "0.1.0"
__all__ = ["__version__"]
