"""Shoe and box types as data: one validated YAML file per type (see docs/simulator.md for every key)."""

from domain.catalogue.loader import (
                                      BoxModel,
                                      CatalogueError,
                                      MaterialSpread,
                                      ShoeModel,
                                      box_names,
                                      load_box,
                                      load_shoe,
                                      shoe_names,
)

__all__ = ["BoxModel", "CatalogueError", "MaterialSpread", "ShoeModel", "box_names", "load_box", "load_shoe",
           "shoe_names"]
