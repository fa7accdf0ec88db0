"""The furniture catalog: semantic classes with footprints and heights, as data."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Literal

from study.config import build, read_yaml_mapping
from study.errors import ProtocolError

CATALOG_PATH = Path(__file__).with_name("catalog.yaml")

Shape = Literal["box", "circle"]


@dataclass(frozen=True)
class FurnitureClass:
    """One semantic class; circles have ``length == width`` (the diameter)."""

    name: str
    shape: Shape
    length: float
    width: float
    height: float


@dataclass(frozen=True)
class Catalog:
    """All furniture classes and how much generators may jitter their sizes."""

    size_jitter: float
    classes: tuple[FurnitureClass, ...]

    def get(self, name: str) -> FurnitureClass:
        """The class called ``name``."""
        for furniture in self.classes:
            if furniture.name == name:
                return furniture
        raise KeyError(f"no furniture class {name!r}; the catalog has {self.names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.classes)


def load_catalog(path: str | Path = CATALOG_PATH) -> Catalog:
    """Load and validate a furniture catalog file."""
    path = Path(path)
    catalog = build(Catalog, read_yaml_mapping(path), file=str(path))
    for i, c in enumerate(catalog.classes):
        if min(c.length, c.width, c.height) <= 0:
            raise ProtocolError(str(path), f"classes[{i}]", "sizes must be positive")
        if c.shape == "circle" and c.length != c.width:
            raise ProtocolError(str(path), f"classes[{i}]", "a circle needs length == width")
    if not 0 <= catalog.size_jitter < 1:
        raise ProtocolError(str(path), "size_jitter", "expected a fraction in [0, 1)")
    return catalog


@cache
def default_catalog() -> Catalog:
    """The shipped catalog, loaded once."""
    return load_catalog()
