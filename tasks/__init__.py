"""Luigi tasks, one per stage. `luigi --module tasks RunBenchmark` runs the whole DAG.

Every task is exported here so that Luigi finds it by name.
"""

from tasks.annotate import Annotate
from tasks.assets import GenerateAssets
from tasks.base import SkipObject, StageTask, StoreTarget, all_stage_tasks
from tasks.config import pipeline, setup_run_log
from tasks.dataset import MakeDataset
from tasks.evaluate import Evaluate
from tasks.generate import GenerateImages
from tasks.import_gapartnet import ImportGAPartNet
from tasks.interaction import CollectTrials
from tasks.manipulation import ManipulationBenchmark
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.report import RunBenchmark
from tasks.runner import Item, PerItemStage
from tasks.train_bc import TrainBehaviourCloning
from tasks.train_perception import TrainPerception
from tasks.train_teacher import TrainTeacher2D
from tasks.train_where2act import TrainWhere2act

setup_run_log()

__all__ = [
    "Annotate",
    "CollectTrials",
    "Evaluate",
    "GenerateAssets",
    "GenerateImages",
    "ImportGAPartNet",
    "Item",
    "MakeDataset",
    "ManipulationBenchmark",
    "PerItemStage",
    "Render",
    "RunBenchmark",
    "SamplePoints",
    "SkipObject",
    "TrainBehaviourCloning",
    "StageTask",
    "StoreTarget",
    "TrainPerception",
    "TrainTeacher2D",
    "TrainWhere2act",
    "all_stage_tasks",
    "pipeline",
]
