"""Evaluation of part perception from predictions only (docs/conventions.md §9).

The public functions tests and stages call:
    instance_ap(pred_masks, pred_classes, pred_scores, gt_masks, gt_classes, iou_thresholds) -> {"ap", "mAP", "AP50"}
    rotation_error(R_pred, R_gt, part_class) -> degrees      box_iou_3d((R, t, S), (R, t, S)) -> float
"""

from pipeline.evaluation.instance_ap import IOU_THRESHOLDS, instance_ap
from pipeline.evaluation.pose_errors import box_iou_3d, rotation_error

__all__ = ["IOU_THRESHOLDS", "box_iou_3d", "instance_ap", "rotation_error"]
