"""One procedural generator per object category (23). Each builds a small family of shapes at realistic metric
sizes with randomised dimensions, part counts, placements, handle styles and materials.

A generator takes a `Kit` (the object being built plus its seeded rng) and adds links; the body is always the first
link. The part inventory of every category is listed in `INVENTORY` (and in docs/assets.md).
"""

from pipeline.assets import categories_large, categories_small  # noqa: F401 - each registers its generators
from pipeline.assets.category_kit import GENERATORS, INVENTORY, Generator

__all__ = ["GENERATORS", "INVENTORY", "Generator"]
