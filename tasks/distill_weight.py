"""The `--distill-weight` shared by the tasks that name a perception network (TrainPerception, Evaluate,
ManipulationBenchmark): unset, the profile's `distill_weight` (`pipeline.perception.perception_training`)."""

from __future__ import annotations

import luigi


class DistillWeighted:
    """Mixin: the parameter, declared once for the three tasks; each fingerprints `distill_weight_of`."""

    distill_weight = luigi.OptionalFloatParameter(
        default=None, description="weight of L_2D-3D (disco only; 0: generated colours without distillation; "
        "unset: the profile's, `quick` 0.3, the seed's 1 elsewhere)")
