"""Pydantic models: profiles, store metadata, and the contract of every stage's store (the one stage registry)."""

from schemas.contracts import ArraySpec, StageContract, all_contracts, contract, register, stage_meta_model, task_name
from schemas.learned_stages import BehaviourCloningMeta, TrialsMeta, Where2actMeta
from schemas.profile import PROFILES, Profile, get_profile
from schemas.stages import (
                            AnnotateMeta,
                            AssetsMeta,
                            EvaluateMeta,
                            GeneratedMeta,
                            ManipulationMeta,
                            PerceptionMeta,
                            PointsMeta,
                            RenderMeta,
                            ReportMeta,
                            TeacherMeta,
                            TrainingMeta,
)
from schemas.store_meta import SCHEMA_VERSION, SkippedObject, StageMeta, StoreMeta

__all__ = [
    "PROFILES",
    "PerceptionMeta",
    "SCHEMA_VERSION",
    "AnnotateMeta",
    "ArraySpec",
    "AssetsMeta",
    "EvaluateMeta",
    "ManipulationMeta",
    "GeneratedMeta",
    "PointsMeta",
    "Profile",
    "RenderMeta",
    "ReportMeta",
    "SkippedObject",
    "StageContract",
    "StageMeta",
    "StoreMeta",
    "TeacherMeta",
    "TrainingMeta",
    "TrialsMeta",
    "BehaviourCloningMeta",
    "Where2actMeta",
    "all_contracts",
    "contract",
    "get_profile",
    "register",
    "stage_meta_model",
    "task_name",
]
