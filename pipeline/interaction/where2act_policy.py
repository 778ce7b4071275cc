"""Where2act at test time (docs/conventions.md §12): a trained `Where2actNet` as an interactive policy for
`interactive_episode.run_interactive_episode`.

Each round: the object's observed pixels (no label of which part is which: the whole cloud, as the trials' clouds
are, `trial.observed_pixels`), `n_points` of them kept (drawn by the episode's seed and the round), the network's
ranked actions on them, best first
(`where2act_training.ranked_actions`: the episode performs the first the arm can reach), with the task's primitive (`trial_item.TASK_PRIMITIVE`).
"""

from __future__ import annotations

import numpy as np

from models.where2act_net import Where2actNet
from pipeline.interaction.interactive_episode import TRIES, InteractivePolicy
from pipeline.interaction.primitives import Action
from pipeline.interaction.trial import observed_pixels
from pipeline.interaction.trial_item import TASK_PRIMITIVE
from pipeline.interaction.where2act_training import ranked_actions
from pipeline.manipulation.episode_scene import Observation
from pipeline.seeding import derive_seed

TOP_POINTS = 512
"""the most actionable points a round ranks actions on"""
SPREAD = 0.08
"""metres between the points of a round's ranked actions (`ranked_actions`): the `TRIES` a round may take spread
over the actionable regions (with 0, the 32 best of the 64 most actionable points of `8493948`'s network lay in
one region; in 3 of `quick`'s 13 train-split episodes none of them was within the arm's reach in the first round)"""
SAMPLES = 16
"""directions drawn as the trials draw theirs, scored by the critic beside the actor's proposals at each point"""


def where2act_policy(net: Where2actNet, voxel: float, task: str, n_points: int, seed: int,
                     top_points: int = TOP_POINTS, spread: float = SPREAD, samples: int = SAMPLES
                     ) -> InteractivePolicy:
    """The policy of the module for `task`, its rounds' point draws seeded by `seed`."""
    primitive = TASK_PRIMITIVE[task]
    rounds = [0]

    def policy(obs: Observation) -> list[Action] | None:
        points, normals, _ = observed_pixels(obs)
        if len(points) < 16:
            return None
        rng = np.random.default_rng(derive_seed(seed, "where2act", f"round/{rounds[0]}"))
        rounds[0] += 1
        keep = rng.choice(len(points), min(n_points, len(points)), replace=False)
        kept = points[keep]
        return [Action(kept[c.point], c.approach, c.close, primitive)
                for c in ranked_actions(net, kept, normals[keep], voxel, top_points, n=TRIES, spread=spread,
                                        samples=samples, rng=rng)]

    return policy
