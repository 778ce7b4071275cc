"""The contract of every stage store: its arrays and its metadata model (docs/architecture.md).

Dimensions: O objects, P parts, V views, N points, I instances, K generated variants, L links, D joints (both padded
to the largest object). Lengths are metres in the OpenCV camera frame unless an array says otherwise.
"""

from __future__ import annotations

from typing import Any

from schemas.contracts import ArraySpec as A
from schemas.contracts import StageContract, register
from schemas.store_meta import StageMeta

NAN = float("nan")
VIEW_IMAGE = ("view", "row", "col")
OBJ = ("object",)
INST = ("instance",)


class AssetsMeta(StageMeta):
    STAGE = "assets"
    source: str
    """'procedural' or the imported root directory"""
    objects_dir: str
    categories: dict[str, int]
    parts: dict[str, int]


class RenderMeta(StageMeta):
    STAGE = "render"
    image_size: int
    fov_deg: float
    views_per_object: int
    n_views: int


class PointsMeta(StageMeta):
    STAGE = "points"
    n_points: int
    n_views: int


class AnnotateMeta(StageMeta):
    STAGE = "annotate"
    n_views: int
    n_views_without_part: int = 0
    n_instances: int
    instances_per_class: dict[str, int]


class GeneratedMeta(StageMeta):
    STAGE = "generated"
    backend: str
    variants: int
    controlnet_dir: str = ""
    steps: int = 0


class FitMeta(StageMeta):
    """What every run of `pipeline.perception.fit.fit` records besides its curves and weights."""

    val_objects: list[str]
    epochs_run: int
    best_epoch: int
    """0-based epoch whose weights are stored"""
    stopped_early: bool
    resumed_epochs: int = 0
    device: str
    seconds_per_epoch: float


class TrainingMeta(FitMeta):
    """What every training stage on views records besides its curves and weights."""

    n_train_views: int
    n_val_views: int
    val_miou: float
    """validation semantic mIoU of the stored weights"""


class TeacherMeta(TrainingMeta):
    STAGE = "teacher"
    width: int
    backbone: str = ""


class PerceptionMeta(TrainingMeta):
    STAGE = "perception"
    method: str
    feature_dim: int
    distill_weight: float
    majority_miou: float
    """validation mIoU of predicting the most frequent class everywhere (chance level)"""
    teacher: str = ""
    """fingerprint of the teacher store distillation used ('' without distillation)"""
    levels: int = 7
    """depth of the sparse UNet"""
    forward: dict[str, Any] = {}
    """the forward path's settings (`pipeline.perception.forward.ForwardConfig`), which inference reuses"""


class EvaluateMeta(StageMeta):
    STAGE = "evaluate"
    method: str
    feature_dim: int
    distill_weight: float
    perception: str
    """fingerprint of the evaluated perception store"""
    splits: list[str]
    n_views: dict[str, int]
    n_predictions: int
    inlier_threshold: float
    bootstrap_samples: int
    classes_without_gt: dict[str, list[str]]
    """per split: the part classes with no ground-truth instance there (left out of its mAP / AP50)"""


class ManipulationMeta(StageMeta):
    STAGE = "manipulation"
    method: str
    feature_dim: int
    distill_weight: float
    splits: list[str]
    perception: str
    """fingerprint of the store of the network the method used (perception, or a learned baseline's policy; ''
    for the oracle)"""
    n_episodes: int
    success_rate: dict[str, dict[str, float]]
    """task -> split -> fraction of episodes that succeeded (NaN: no episode)"""
    n_candidates: dict[str, dict[str, int]]
    """task -> split -> episodes run"""
    sim_hz: int
    control_hz: int
    max_steps: int
    estimate_noise: list[float] = [0.0, 0.0]
    """the oracle's box error [metres, degrees] (the tolerance curve); [0, 0] exact"""


class ReportMeta(StageMeta):
    STAGE = "report"
    stages: dict[str, str]
    """upstream stage -> fingerprint of the store this report summarises"""


ASSETS = register(StageContract(
    stage="assets", task="GenerateAssets", meta=AssetsMeta, item="object",
    doc="one row per usable object (GenerateAssets, or ImportGAPartNet --root-dir DIR) and its part table",
    arrays=(
        A("object_id", "str", OBJ), A("category", "str", OBJ),
        A("split", "str", OBJ, doc="train | intra_test | outer_test"),
        A("path", "str", OBJ, doc="absolute folder (or URL) of the object in GAPartNet format"),
        A("n_links", "int32", OBJ), A("n_joints", "int32", OBJ),
        A("part_object", "int32", ("part",), doc="index into the object table"),
        A("part_link", "str", ("part",)), A("part_class", "int8", ("part",), doc="1-9"),
        A("part_bbox", "float64", ("part", "corner", "xyz"), doc="world metres at rest, GAPartNet corner order"),
    )))

RENDER = register(StageContract(
    stage="render", task="Render", meta=RenderMeta, item="object",
    doc="randomised SAPIEN views of every object; per object its link and joint tables",
    arrays=(
        A("rgb", "uint8", (*VIEW_IMAGE, "channel"), chunk_lead=1),
        A("depth", "float32", VIEW_IMAGE, chunk_lead=1, doc="metres, 0 = background"),
        A("link_seg", "int16", VIEW_IMAGE, chunk_lead=1, fill_value=-1,
          doc="-1 background, else index into the object's link_names"),
        A("K", "float64", ("view", "i", "j")), A("cam2world", "float64", ("view", "i", "j"), doc="OpenCV axes"),
        A("qpos", "float32", ("view", "joint"), fill_value=NAN, doc="order of the object's joint_names"),
        A("link_pose", "float64", ("view", "link", "i", "j"), fill_value=NAN, doc="world, per link"),
        A("ambient", "float32", ("view",)), A("view_index", "int32", ("view",), doc="number within its object"),
        A("view_object", "int32", ("view",), doc="index into the object table"),
        A("object_id", "str", OBJ), A("category", "str", OBJ), A("split", "str", OBJ), A("path", "str", OBJ),
        A("assets_index", "int32", OBJ, doc="row in the assets store"),
        A("link_names", "str", ("object", "link"), fill_value=""),
        A("joint_names", "str", ("object", "joint"), fill_value=""),
        A("joint_types", "str", ("object", "joint"), fill_value=""),
        A("joint_limits", "float64", ("object", "joint", "bound"), fill_value=NAN),
        A("n_links", "int32", OBJ), A("n_dof", "int32", OBJ),
    )))

POINTS = register(StageContract(
    stage="points", task="SamplePoints", meta=PointsMeta, item="object",
    doc="per usable view: back-projected foreground, farthest-point-sampled to n_points",
    arrays=(
        A("xyz", "float32", ("view", "point", "xyz"), chunk_lead=1, doc="camera frame, metres"),
        A("rgb", "uint8", ("view", "point", "channel"), chunk_lead=1),
        A("pixel", "int32", ("view", "point", "rowcol"), chunk_lead=1, doc="(row, col) in the render"),
        A("link", "int16", ("view", "point"), chunk_lead=1, doc="index into the object's link_names"),
        A("center", "float64", ("view", "xyz"), doc="unit ball: (xyz - center) / radius"),
        A("radius", "float64", ("view",)),
        A("render_view", "int64", ("view",), doc="the view's index in the render store"),
        A("view_object", "int32", ("view",), doc="index into the render store's object table"),
    )))

ANNOTATE = register(StageContract(
    stage="annotate", task="Annotate", meta=AnnotateMeta, item="object",
    doc="per point semantic / instance / NPCS, per instance posed box, pose and joint (same views as points)",
    arrays=(
        A("sem", "int8", ("view", "point"), chunk_lead=1, doc="0 others, 1-9 part class"),
        A("ins", "int32", ("view", "point"), chunk_lead=1, fill_value=-100, doc="-100 none, else inst_index"),
        A("npcs", "float32", ("view", "point", "xyz"), chunk_lead=1),
        A("view_has_part", "bool", ("view",), doc="some point of the view belongs to a GAPart; views without one "
          "are left out of training batches, as the reference drops them"),
        A("inst_view", "int64", INST, doc="view in the points store"), A("inst_index", "int32", INST),
        A("inst_link", "str", INST), A("inst_joint_type", "str", INST), A("inst_class", "int8", INST),
        A("inst_bbox", "float64", ("instance", "corner", "xyz"), doc="camera frame, GAPartNet corner order"),
        A("inst_R", "float64", ("instance", "i", "j")), A("inst_t", "float64", ("instance", "xyz")),
        A("inst_size", "float64", ("instance", "xyz")), A("inst_joint_axis", "float64", ("instance", "xyz")),
        A("inst_joint_origin", "float64", ("instance", "xyz")),
        A("inst_joint_range", "float64", ("instance", "bound")), A("inst_qpos", "float64", INST),
        A("inst_n_points", "int32", INST),
    )))

GENERATED = register(StageContract(
    stage="generated", task="GenerateImages", meta=GeneratedMeta, item="object",
    doc="K depth-conditioned images per rendered view, pixel-aligned with the render store",
    arrays=(
        A("rgb", "uint8", ("view", "variant", "row", "col", "channel"), chunk_lead=1),
        A("prompt", "str", ("view", "variant")), A("seed", "int64", ("view", "variant")),
    )))

EPOCH = ("epoch",)
CURVES = (A("epoch", "int32", EPOCH, doc="0-based"), A("train_loss", "float64", EPOCH),
          A("val_loss", "float64", EPOCH), A("val_miou", "float64", EPOCH), A("val_accuracy", "float64", EPOCH),
          A("seconds", "float64", EPOCH, doc="wall time of the epoch, validation included"))
WEIGHTS_DOC = ("weights/<module>/<parameter>: the best epoch's state dict (module 'teacher'; 'net' and, with "
               "distillation, 'domain' and 'semantic'); figure curves.png: the curves")

TEACHER = register(StageContract(
    stage="teacher", task="TrainTeacher2D", meta=TeacherMeta,
    doc="the 2D teacher E2D trained on 2D part segmentation of renders and generated images. " + WEIGHTS_DOC,
    arrays=(*CURVES, A("seg", "float64", EPOCH, doc="training cross-entropy"))))

PERCEPTION = register(StageContract(
    stage="perception", task="TrainPerception", meta=PerceptionMeta,
    doc="the 3D part perception network of one method (baseline | disco) and feature dimension. " + WEIGHTS_DOC,
    arrays=(*CURVES, *(A(t, "float64", EPOCH, doc="training loss term") for t in
                       ("sem", "offset_l1", "offset_dir", "score", "npcs", "distill")),
            *(A(f"val_{t}", "float64", EPOCH, doc="validation loss term") for t in
              ("sem", "offset_l1", "offset_dir", "score", "npcs")),
            A("val_class_iou", "float64", ("epoch", "class"), doc="validation IoU of each class (0 others, 1-9 "
              "the part classes) from the labels of the foreground rule; NaN for a class the views do not hold"))))

VIEW, PRED, ROW = ("view",), ("prediction",), ("row",)
EVALUATE = register(StageContract(
    stage="evaluate", task="Evaluate", meta=EvaluateMeta, item="object",
    doc="predictions only, on the intra_test and outer_test views of one method's network (one item per test "
        "object): per view and point, per predicted instance (pose, box, joint, its match and pose errors), and one "
        "summary row per split, computed from the per-view arrays alone (view_confusion, view_gt_count, pred_tp). "
        "Markdown tables ap_per_class.md and pose.md and figures segmentation_<split>.png beside the arrays",
    arrays=(A("view", "int64", VIEW, doc="row of the points store"), A("view_split", "str", VIEW),
            A("view_object", "str", VIEW),
            A("view_confusion", "int64", ("view", "predicted", "true"), doc="semantic confusion of the view's "
              "points, classes 0-9"),
            A("view_gt_count", "int64", ("view", "class"), doc="ground-truth instances of the view per class 0-9 "
              "(0 unused): the AP denominators"),
            A("pred_sem", "int8", ("view", "point"), chunk_lead=1, doc="0 background (foreground score below the network's fg_threshold)"),
            A("pred_fg", "float32", ("view", "point"), chunk_lead=1, doc="1 - p(others)"),
            A("pred_ins", "int32", ("view", "point"), chunk_lead=1, fill_value=-1,
              doc="row of the prediction table, -1 none"),
            A("pred_npcs", "float32", ("view", "point", "xyz"), chunk_lead=1),
            A("pred_view", "int64", PRED, doc="row of the points store"), A("pred_split", "str", PRED),
            A("pred_class", "int8", PRED), A("pred_score", "float32", PRED),
            A("pred_n_points", "int32", PRED), A("pred_pose_ok", "bool", PRED),
            A("pred_R", "float64", ("prediction", "i", "j"), doc="camera frame, part axes as columns"),
            A("pred_t", "float64", ("prediction", "xyz"), doc="box centre, metres"),
            A("pred_size", "float64", ("prediction", "xyz"), doc="metres"),
            A("pred_bbox", "float64", ("prediction", "corner", "xyz"), doc="GAPartNet corner order"),
            A("pred_joint_type", "str", PRED), A("pred_joint_axis", "float64", ("prediction", "xyz")),
            A("pred_joint_origin", "float64", ("prediction", "xyz")),
            A("pred_match", "int64", PRED, doc="row of the annotate instance table (IoU > 0.5, same class), -1 none"),
            A("pred_match_iou", "float64", PRED),
            A("pred_tp", "bool", ("prediction", "threshold"), doc="a true positive at each AP IoU threshold "
              "(matched within its view, in decreasing score)"),
            *(A(e, "float64", PRED, doc="NaN when unmatched or undefined") for e in
              ("rot_err_deg", "trans_err_cm", "scale_err", "iou_3d", "axis_err_deg", "origin_err_cm")),
            A("ap_threshold", "float64", ("threshold",)),
            A("method", "str", ROW), A("feature_dim", "int64", ROW), A("distill_weight", "float64", ROW),
            A("split", "str", ROW), A("mAP", "float64", ROW), A("AP50", "float64", ROW), A("mIoU", "float64", ROW),
            A("mAP_ci", "float64", ("row", "bound"), doc="95 % bootstrap interval over objects"),
            A("AP50_ci", "float64", ("row", "bound")), A("mIoU_ci", "float64", ("row", "bound")),
            A("ap", "float64", ("row", "threshold", "part_class"), doc="NaN: no ground truth in the split"),
            A("class_iou", "float64", ("row", "class")),
            A("n_ap_classes", "int64", ROW), A("n_iou_classes", "int64", ROW), A("n_views", "int64", ROW),
            A("n_objects", "int64", ROW), A("n_matched", "int64", ROW),
            A("acc_5_5", "float64", ROW), A("acc_10_10", "float64", ROW))))

EPISODE, FRAME = ("episode",), ("frame",)
MANIPULATION = register(StageContract(
    stage="manipulation", task="ManipulationBenchmark", meta=ManipulationMeta, item="episode",
    doc="one row per episode of the manipulation benchmark (one method), and key frames of the recorded episodes",
    arrays=(
        A("task", "str", EPISODE, doc="open_drawer | open_door | manipulate_handle | press_button"),
        A("object_id", "str", EPISODE), A("link", "str", EPISODE, doc="the target part's link"),
        A("split", "str", EPISODE), A("method", "str", EPISODE),
        A("success", "bool", EPISODE), A("steps", "int32", EPISODE, doc="control steps run"),
        A("failure", "str", EPISODE, doc="'' on success, else one of pipeline.manipulation.success.FAILURES"),
        A("final_progress", "float64", EPISODE),
        A("placement", "float64", ("episode", "row", "col"), fill_value=float("nan"),
          doc="the object root's world pose (4×4) the episode ran with: the oracle's placement search, reused by "
              "the other methods; NaN when it failed before one"),
        A("scale", "float64", EPISODE, fill_value=float("nan"), doc="the object's scale in the episode"),
        A("detail", "str", EPISODE, doc="a perception miss: what the network predicted instead (no instance of the "
                                        "task's class, or the nearest one's distance from the reach point); '' else"),
        A("estimate_offset", "float64", EPISODE, fill_value=float("nan"),
          doc="metres between the estimated and the true target part's box centre; NaN without an estimate"),
        A("progress", "float32", ("episode", "step"), fill_value=float("nan"),
          doc="fraction of the part's motion range per control step; NaN after the episode ended"),
        A("frame_rgb", "uint8", ("frame", "row", "col", "channel"), chunk_lead=1,
          doc="report-camera key frames of the recorded episodes"),
        A("frame_episode", "int32", FRAME, doc="row of the episode the frame belongs to"),
        A("frame_step", "int32", FRAME, doc="control step of the frame"),
        A("demo_points", "float32", ("demo", "point", "xyz"), chunk_lead=256,
          doc="the exact oracle's train-split episodes as demonstrations (docs/conventions.md §13): the object's "
              "observed points (world metres) of each observation, every DEMO_EVERY control steps"),
        A("demo_state", "float32", ("demo", "state"), doc="the robot's state (joints 9, TCP position 3, TCP "
                                                          "rotation's first two columns 6)"),
        A("demo_action", "float32", ("demo", "action"),
          doc="the commanded TCP pose at the next observation from the TCP now (translation metres, rotation "
              "vector radians, world) and the fingers' commanded width over their open width"),
        A("demo_episode", "int32", ("demo",), doc="row of the episode the observation belongs to"),
        A("demo_step", "int32", ("demo",), doc="control step of the observation"),
    )))

REPORT = register(StageContract(
    stage="report", task="RunBenchmark", meta=ReportMeta,
    doc="one row per upstream stage store the report summarises",
    arrays=(A("stage", "str", ("stage",)), A("fingerprint", "str", ("stage",)), A("objects", "int64", ("stage",)),
            A("skipped", "int64", ("stage",))),
))
