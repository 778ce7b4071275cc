"""Run profiles: one `Profile` per scale (smoke, quick, paper).

A profile holds every size-like knob of the pipeline. Stages read the fields they need and pass them, as
significant parameters, into their fingerprint. Fields grow with later stages; a new field must get a default
so that older configs keep validating.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class Profile(BaseModel):
    """Sizes and budgets for one scale of the pipeline."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    description: str
    seed: int = Field(default=0, description="root seed; every stage/object seed derives from it")
    # assets
    objects_per_category: int = Field(ge=1, description="objects per seen category (train + intra-test)")
    intra_test_per_category: int = Field(ge=0, description="of those, held out as intra-test")
    objects_per_unseen_category: int = Field(ge=1, description="objects per unseen category (outer-test)")
    # render
    views_per_object: int = Field(ge=1)
    image_size: int = Field(ge=16, description="square render size in pixels")
    fov_deg: float = Field(default=35.0, gt=0, lt=180)
    # points
    n_points: int = Field(ge=16, description="farthest-point-sampled points per view")
    # generation
    generated_variants: int = Field(ge=0, description="depth-conditioned images per view")
    # training (used by later stages)
    epochs: int = Field(default=1, ge=1)
    batch_size: int = Field(default=1, ge=1)


PROFILES: dict[str, Profile] = {
    "smoke": Profile(
        name="smoke",
        description="seconds to a few minutes, for tests; never used to report a result",
        objects_per_category=2,
        intra_test_per_category=1,
        objects_per_unseen_category=1,
        views_per_object=2,
        image_size=128,
        n_points=512,
        generated_variants=1,
        epochs=1,
        batch_size=2,
    ),
    "quick": Profile(
        name="quick",
        description="the default main job on a 2-core CPU machine, end to end in about half an hour",
        objects_per_category=4,
        intra_test_per_category=1,
        objects_per_unseen_category=2,
        views_per_object=4,
        image_size=800,
        n_points=20000,
        generated_variants=1,
        epochs=20,
        batch_size=4,
    ),
    "paper": Profile(
        name="paper",
        description="the seed's scale: 32 views per object, 800x800, 20k points, up to 400 epochs, GPU",
        objects_per_category=60,
        intra_test_per_category=12,
        objects_per_unseen_category=40,
        views_per_object=32,
        image_size=800,
        n_points=20000,
        generated_variants=2,
        epochs=400,
        batch_size=16,
    ),
}


def get_profile(name: str) -> Profile:
    """Return the named profile, or raise ValueError listing the valid names."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {sorted(PROFILES)}") from None
