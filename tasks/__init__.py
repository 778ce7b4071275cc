"""Luigi tasks, one per stage. `luigi --module tasks RunBenchmark` runs the whole DAG.

Every task is exported here so that Luigi finds it by name.
"""

from tasks.assets import GenerateAssets, ImportGAPartNet
from tasks.base import STAGE_REGISTRY, SkipObject, StageTask, StoreTarget, all_stage_tasks
from tasks.config import pipeline, setup_run_log
from tasks.dataset import MakeDataset
from tasks.report import RunBenchmark

setup_run_log()

__all__ = [
    "STAGE_REGISTRY",
    "GenerateAssets",
    "ImportGAPartNet",
    "MakeDataset",
    "RunBenchmark",
    "SkipObject",
    "StageTask",
    "StoreTarget",
    "all_stage_tasks",
    "pipeline",
]
