"""Shoe and box types as data: one validated YAML file per type (physics, appearance, nominal size) and an
index naming the default and the paper's types (see docs/simulator.md for every key)."""

from domain.catalogue.appearance import ShoeAppearance
from domain.catalogue.loader import (
    BoxModel,
    CatalogueError,
    CatalogueIndex,
    MaterialSpread,
    ShoeModel,
    box_names,
    default_shoe,
    load_box,
    load_index,
    load_shoe,
    paper_shoes,
    shoe_names,
)

__all__ = ["BoxModel", "CatalogueError", "CatalogueIndex", "MaterialSpread", "ShoeAppearance", "ShoeModel",
           "box_names", "default_shoe", "load_box", "load_index", "load_shoe", "paper_shoes", "shoe_names"]
