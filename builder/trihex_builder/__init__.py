"""trihex_builder: offline construction of the trihex tiling and its tables."""
__version__ = "0.1.0"
