"""Run profiles: one `Profile` per scale (smoke, quick, paper).

A profile holds every size-like knob of the pipeline. Stages read the fields they need and pass them, as
significant parameters, into their fingerprint. Fields grow with later stages; a new field must get a default
so that older configs keep validating.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

TOLERANCE_GRID = ("0,0", "0.01,0", "0.02,0", "0.04,0", "0,5", "0,10", "0.02,10")
"""the default tolerance curve: exact, translation alone, rotation alone, and the issue's 2 cm + 10° together"""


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
    closed_view_fraction: float = Field(default=0.0, ge=0, le=1, description="chance that a Render view has every "
                                        "joint at its modelled, closed position instead of uniform within its "
                                        "limits (GAPartNet: 0, uniform; the manipulation episodes start closed)")
    image_size: int = Field(ge=16, description="square render size in pixels")
    fov_deg: float = Field(default=35.0, gt=0, lt=180)
    # points
    n_points: int = Field(ge=16, description="farthest-point-sampled points per view")
    # generation
    generated_variants: int = Field(ge=0, description="depth-conditioned images per view")
    # training (TrainTeacher2D, TrainPerception; docs/conventions.md §10)
    epochs: int = Field(default=1, ge=1, description="epoch limit of TrainPerception (the seed: 400)")
    batch_size: int = Field(default=1, ge=1, description="views per optimisation step")
    warmup_epochs: int = Field(default=0, ge=0, description="epochs before ScoreNet and the NPCS head switch on")
    patience: int = Field(default=10, ge=1, description="early stopping: epochs without a better validation loss")
    learning_rate: float = Field(default=1e-3, gt=0, description="Adam")
    voxel_size: float = Field(default=0.02, gt=0, description="unit-ball units (the seed's 100^3 grid)")
    val_fraction: float = Field(default=0.1, ge=0, lt=1, description="train objects held out for early stopping")
    class_weight_power: float = Field(default=0.0, ge=0, le=1, description="semantic cross-entropy weighted by "
                                      "(1/class frequency)^power; 0 = plain, the seed's")
    sem_dice_weight: float = Field(default=0.0, ge=0, description="weight of a soft Dice loss (per class, mean "
                                   "over the classes present) added to the semantic cross-entropy; 0 = none, the "
                                   "seed's (tried on `quick`: docs/conventions.md §10)")
    weight_average: float = Field(default=0.0, ge=0, lt=1, description="decay per optimisation step of the moving "
                                  "average of TrainPerception's weights kept and validated from epoch warmup_epochs "
                                  "on; 0 = the trained weights, the seed's (docs/conventions.md §10)")
    max_proposals: int = Field(default=64, ge=1, description="proposals per batch for ScoreNet and the NPCS head "
                               "(class-stratified when a batch has more)")
    cluster_radius: float = Field(default=0.03, gt=0, description="dual-set clustering radius, unit-ball units "
                                  "(the seed: 0.03 at 20,000 points; sparser clouds need more)")
    unet_levels: int = Field(default=7, ge=2, le=8, description="depth of the sparse UNet (the seed: 7)")
    fg_threshold: float = Field(default=0.4, ge=0, le=1, description="the foreground rule: a point is foreground "
                                "when its calibrated 1 - p(others) is at least this, in training's proposals, "
                                "validation, Evaluate and the episodes alike (the seed: 0.4; `quick`'s chosen on "
                                "validation, docs/conventions.md §10)")
    proposal_cell: float = Field(default=0.02, gt=0, description="floor of a ScoreNet / NPCS proposal grid cell, "
                                 "unit-ball units (GAPartNet: 50 cells per unit at most)")
    distill_pixels: int = Field(default=1024, ge=16, description="pixels per view in L_2D-3D (InfoNCE)")
    distill_weight: float = Field(default=1.0, ge=0, description="weight of L_2D-3D for `disco` where no "
                                  "--distill-weight is given (the seed: 1; `quick`'s chosen on validation, "
                                  "docs/conventions.md §10)")
    teacher_epochs: int = Field(default=1, ge=1)
    teacher_batch_size: int = Field(default=8, ge=1)
    teacher_learning_rate: float = Field(default=1e-3, gt=0, description="Adam, for the 2D teacher")
    teacher_width: int = Field(default=64, ge=8, description="the 2D encoder's first stage width (ResNet-18: 64)")
    # evaluation (Evaluate; docs/conventions.md §9)
    pose_inlier_threshold: float = Field(default=0.02, gt=0, description="RANSAC inlier distance of the NPCS pose "
                                         "fit, unit-ball units")
    ransac_iterations: int = Field(default=100, ge=1)
    pose_extent_quantile: float = Field(default=1.0, gt=0, le=1, description="a fitted box's half extent per axis: "
                                        "this quantile of its inliers' |NPCS| (1: the maximum)")
    pose_face_classes: list[str] = Field(default_factory=list, description="part classes (names) whose fitted "
                                         "box is then corrected by the face their points show (docs/conventions.md "
                                         "§9, 'Face fit'; []: the seed's NPCS fit alone)")
    pose_hinge_classes: list[str] = Field(default_factory=list, description="hinged part classes (names) whose "
                                          "hinge edge is then read off the fixed handles fitted on them, opposite "
                                          "the handle (docs/conventions.md §9, 'Hinge from the handle'; []: the "
                                          "NPCS fit's edge)")
    bootstrap_samples: int = Field(default=1000, ge=0, description="resamplings of objects for the 95 % intervals")
    test_time_views: int = Field(default=1, ge=1, le=8, description="views of the point heads averaged at inference "
                                 "(Evaluate and the episodes): the view, mirrored, turned about the camera's "
                                 "vertical axis (docs/conventions.md §10; 1: the seed's single pass)")
    # manipulation (ManipulationBenchmark; docs/conventions.md §11)
    manipulation_candidates: int = Field(default=20, ge=1, description="candidate objects per task and split (the "
                                         "seed: 20 and 20)")
    manipulation_spares: int = Field(default=5, ge=0, description="more draws per task and split that the exact "
                                     "oracle runs, so that every method gets manipulation_candidates the oracle "
                                     "completed where the split has them (the seed keeps the objects its "
                                     "heuristics complete)")
    manipulation_max_steps: int = Field(default=1000, ge=1, description="control steps an episode may take")
    tolerance_grid: list[str] = Field(default_factory=lambda: list(TOLERANCE_GRID), description="the report's "
                                      "tolerance curve: 'METRES,DEGREES' of oracle box error per cell, each a "
                                      "ManipulationBenchmark on the train split's candidates ([]: no curve)")
    # learning from interaction (CollectTrials; docs/conventions.md §12)
    interaction_trials: int = Field(default=20, ge=1, description="interaction trials per scene of the oracle's "
                                    "completed train-split episodes (Where2act's data)")
    trial_points: int = Field(default=4096, ge=16, description="observed points kept per trial (the contact first)")
    where2act_epochs: int = Field(default=30, ge=1, description="epoch limit of TrainWhere2act")
    where2act_batch_size: int = Field(default=8, ge=1, description="trials per optimisation step")
    where2act_learning_rate: float = Field(default=1e-3, gt=0, description="Adam, for TrainWhere2act")
    # learning from demonstrations (TrainBehaviourCloning; docs/conventions.md §13)
    demo_points: int = Field(default=512, ge=8, description="observed object points per observation of a "
                             "demonstration and of the behaviour-cloned policy")
    bc_epochs: int = Field(default=150, ge=1, description="epoch limit of TrainBehaviourCloning")
    bc_batch_size: int = Field(default=64, ge=1, description="observation-action pairs per optimisation step")
    bc_learning_rate: float = Field(default=1e-3, gt=0, description="Adam, for TrainBehaviourCloning")
    bc_patience: int = Field(default=40, ge=1, description="early stopping of TrainBehaviourCloning: epochs without a "
                             "better validation loss (chosen on validation: on quick its loss on held-out objects fell "
                             "to the epoch limit, 100, with a 36-epoch gap between two improvements; the perception "
                             "stages' patience of 6 stopped it at epoch 41)")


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
        epochs=3,
        batch_size=2,
        warmup_epochs=1,
        patience=5,
        learning_rate=1e-2,
        class_weight_power=0.5,
        weight_average=0.5,
        max_proposals=16,
        unet_levels=4,
        cluster_radius=0.1,
        distill_pixels=128,
        teacher_epochs=1,
        teacher_batch_size=4,
        teacher_width=16,
        ransac_iterations=50,
        pose_face_classes=["hinge_door", "hinge_lid", "slider_lid"],
        pose_hinge_classes=["hinge_door"],
        bootstrap_samples=50,
        test_time_views=2,
        manipulation_candidates=1,
        manipulation_spares=0,
        tolerance_grid=["0.02,10"],
        interaction_trials=2,
        trial_points=256,
        where2act_epochs=2,
        where2act_batch_size=2,
        demo_points=64,
        bc_epochs=2,
        bc_batch_size=16,
    ),
    "quick": Profile(
        name="quick",
        description="the default main job on a 2-core CPU machine (end to end: see the README's make "
                    "benchmark row)",
        objects_per_category=8,
        intra_test_per_category=1,
        objects_per_unseen_category=2,
        views_per_object=3,
        closed_view_fraction=1 / 3,
        image_size=800,
        n_points=20000,
        generated_variants=1,
        epochs=28,
        batch_size=4,
        warmup_epochs=20,
        patience=6,
        learning_rate=1e-2,
        voxel_size=0.03,
        class_weight_power=0.5,
        max_proposals=32,
        fg_threshold=0.3,
        unet_levels=5,
        distill_pixels=1024,
        distill_weight=0.3,
        teacher_epochs=3,
        teacher_batch_size=8,
        teacher_width=32,
        pose_inlier_threshold=0.04,
        pose_extent_quantile=0.9,
        pose_face_classes=["hinge_door", "hinge_lid", "slider_lid"],
        pose_hinge_classes=["hinge_door"],
        test_time_views=6,
        manipulation_candidates=4,
        manipulation_spares=2,
        where2act_epochs=8,
        bc_epochs=100,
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
        warmup_epochs=20,
        patience=40,
        learning_rate=1e-3,
        max_proposals=128,
        unet_levels=6,
        distill_pixels=4096,
        teacher_epochs=100,
        teacher_batch_size=32,
        teacher_width=64,
    ),
}


def get_profile(name: str) -> Profile:
    """Return the named profile, or raise ValueError listing the valid names."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {sorted(PROFILES)}") from None
