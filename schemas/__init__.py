"""Pydantic models: profiles, store metadata, asset annotations."""

from schemas.profile import PROFILES, Profile, get_profile
from schemas.store_meta import (
    SCHEMA_VERSION,
    SkippedObject,
    StageMeta,
    StoreMeta,
    register_stage_meta,
    stage_meta_model,
)

__all__ = [
    "PROFILES",
    "Profile",
    "get_profile",
    "SCHEMA_VERSION",
    "SkippedObject",
    "StageMeta",
    "StoreMeta",
    "register_stage_meta",
    "stage_meta_model",
]
