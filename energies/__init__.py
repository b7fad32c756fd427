"""Built-in energy terms; importing this package registers them."""

from . import arap, intersection, overhang

__all__ = ["arap", "intersection", "overhang"]
