"""The contracts of the learned baselines' stores (docs/conventions.md §12, §13): Where2act's interaction trials and
network, and the behaviour-cloned policy. The demonstrations the policy learns from are arrays of the manipulation
store (`schemas.stages.MANIPULATION`)."""

from __future__ import annotations

from schemas.contracts import ArraySpec as A
from schemas.contracts import StageContract, register
from schemas.stages import EPOCH, NAN, FitMeta
from schemas.store_meta import StageMeta


class TrialsMeta(StageMeta):
    STAGE = "trials"
    n_trials: int
    n_positive: dict[str, int]
    """primitive -> trials labelled positive"""
    n_by_primitive: dict[str, int]
    """primitive -> trials run"""
    seconds_per_trial: float
    trials_per_episode: int
    oracle: str
    """fingerprint of the oracle's train-split manipulation store whose scenes the trials ran in"""


class Where2actMeta(FitMeta):
    STAGE = "where2act"
    n_train_trials: int
    n_val_trials: int
    n_positive: int
    """positive trials among those trained on and held out"""
    val_accuracy: float
    """the critic's accuracy on the held-out trials, stored weights"""
    feature_dim: int
    levels: int
    proposals: int
    voxel: float
    trials: str
    """fingerprint of the trials store"""


class BehaviourCloningMeta(FitMeta):
    STAGE = "bc"
    n_demonstrations: int
    """the oracle's successful train-split episodes learned from (and held out)"""
    n_train_samples: int
    n_val_samples: int
    """observation-action pairs trained on and held out"""
    width: int
    oracle: str
    """fingerprint of the exact oracle's train-split manipulation store (the demonstrations)"""


TRIAL = ("trial",)
TRIALS = register(StageContract(
    stage="trials", task="CollectTrials", meta=TrialsMeta, item="episode",
    doc="one row per interaction trial (Where2act's data, docs/conventions.md §12): a contact on the observed cloud "
        "of a train object in the oracle's scene, an action, a pull or push, and its label",
    arrays=(
        A("task", "str", TRIAL, doc="the task whose scene and primitive the trial used"),
        A("object_id", "str", TRIAL), A("link", "str", TRIAL, doc="the oracle episode's target part link"),
        A("primitive", "str", TRIAL, doc="pull | push"),
        A("contact_link", "str", TRIAL, doc="the link the contact lies on"),
        A("label", "bool", TRIAL, doc="Where2act's rule (pipeline.interaction.trial_label)"),
        A("failure", "str", TRIAL, doc="the control loop's reason ('' when the primitive ran to its end)"),
        A("q_delta", "float64", TRIAL, doc="the contact link's joint motion (metres or radians)"),
        A("cosine", "float64", TRIAL, fill_value=NAN,
          doc="cosine of the touched point's displacement with the intended direction; NaN: it did not move"),
        A("points", "float32", ("trial", "point", "xyz"), chunk_lead=64,
          doc="world metres: the object's observed points, the contact first"),
        A("normals", "float32", ("trial", "point", "xyz"), chunk_lead=64, doc="unit, facing the camera"),
        A("movable", "bool", ("trial", "point"), chunk_lead=64, doc="the point lies on a link a joint moves"),
        A("approach", "float64", ("trial", "xyz"), doc="unit, into the surface"),
        A("close", "float64", ("trial", "xyz"), doc="unit: the direction the fingers close along"),
        A("seconds", "float64", TRIAL, doc="wall time of the trial"),
    )))

WHERE2ACT = register(StageContract(
    stage="where2act", task="TrainWhere2act", meta=Where2actMeta,
    doc="the Where2act-style network (critic, actor, actionability on the sparse UNet) trained on the trials. "
        "weights/net/<parameter>: the best epoch's state dict; figure curves.png: the curves",
    arrays=(A("epoch", "int32", EPOCH, doc="0-based"), A("train_loss", "float64", EPOCH),
            *(A(t, "float64", EPOCH, doc="training loss term") for t in ("critic", "actor", "actionability")),
            A("val_loss", "float64", EPOCH, doc="the critic's term on the held-out trials (early stopping)"),
            *(A(f"val_{t}", "float64", EPOCH, doc="validation loss term") for t in ("actor", "actionability")),
            A("val_accuracy", "float64", EPOCH, doc="the critic's accuracy on the held-out trials"),
            A("seconds", "float64", EPOCH, doc="wall time of the epoch, validation included"))))

BEHAVIOUR_CLONING = register(StageContract(
    stage="bc", task="TrainBehaviourCloning", meta=BehaviourCloningMeta,
    doc="the behaviour-cloned point-cloud policy (PointNet, docs/conventions.md §13) trained on the oracle's "
        "demonstrations. weights/net/<parameter>: the best epoch's state dict; figure curves.png: the curves",
    arrays=(A("epoch", "int32", EPOCH, doc="0-based"), A("train_loss", "float64", EPOCH),
            A("val_loss", "float64", EPOCH, doc="smooth L1 per standardised action number on the held-out "
                                                "objects' demonstrations (early stopping)"),
            A("seconds", "float64", EPOCH, doc="wall time of the epoch, validation included"))))
