"""The public plugin API: the one module a vsbench plugin imports.

Everything a plugin needs is here: ``hookimpl`` and the ``Register`` type of the hooks, the
base classes of each kind of plugin, the types they exchange, and the services a plugin
legitimately uses (train a network, load or combine a dataset, lock a cache folder, write
JSON atomically, read and write a method artifact). Every other vsbench module is internal
and may change between releases; the names here change only with a note in the changelog.

Importing this module is cheap (no torch, numpy, pydantic or yaml), so that
``vsbench plugins list`` stays fast. The names listed in ``_LAZY`` load their module on first
use: ``from vsbench.api import train`` imports the training stack. In a module that your hook
imports, import such names inside the functions that use them (as the builtin plugins do).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from vsbench import __version__
from vsbench.atomic import atomic_write, write_json_atomic, write_text_atomic
from vsbench.data.cache import content_key, datasets_dir, locked
from vsbench.data.cache import home as vsbench_home
from vsbench.errors import PluginError, UsageError, VsbenchError
from vsbench.hookspecs import Register, hookimpl
from vsbench.interrupts import Interrupted
from vsbench.methods import (
    ARTIFACT_FILE,
    MODE_LSD,
    MODE_NAMES,
    MODE_SSD,
    NO_MODE,
    Estimate,
    Method,
    Observation,
    Policy,
    weights_bytes,
)
from vsbench.models.backbone import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    Backbone,
    WeightsNotFoundError,
    find_cached_file,
    load_part,
    load_weights_file,
    widen_conv,
)
from vsbench.models.fusion import Fusion
from vsbench.models.head import Head
from vsbench.network_policy import Network, NetworkPolicy, fast_precision, load_networks
from vsbench.notices import notice
from vsbench.offsets import offset_pose
from vsbench.plans import PlannedTraining, defaults_of, plan_lsd_regressor, plan_switch_networks
from vsbench.profiles import Profile, TrainingSchedule, get_profile
from vsbench.recipes import Recipe
from vsbench.scenes import Motion, Randomization, Scene
from vsbench.suites.executors import CellFunction, Executor
from vsbench.training.results import EvalResult, TrainResult

# name -> module that defines it; loaded on first access (these modules import torch/numpy).
_LAZY: dict[str, str] = {
    # training and evaluation
    "train": "vsbench.training.train",
    "evaluate": "vsbench.training.train",
    "PoseRegression": "vsbench.training.module",
    "resolve_precision": "vsbench.training.precision",
    "make_loss": "vsbench.losses",
    "MseLoss": "vsbench.losses",
    "Eq1Loss": "vsbench.losses",
    "collate_pairs": "vsbench.training.data",
    "channel_stats": "vsbench.training.data",
    "SwappedAndZeroPairs": "vsbench.training.data",
    "library_output": "vsbench.quiet",
    "shared_training": "vsbench.training.shared",
    "shared_pose_training": "vsbench.training.shared",
    "shared_joint_training": "vsbench.training.shared",
    "recording": "vsbench.training.shared",
    # the builtin recipes' training blocks: their settings, the switches' LSD-then-SSD pair
    "DEFAULT_ENCODER": "vsbench.training.pose_recipes",
    "VSBENCH_FIT": "vsbench.training.pose_recipes",
    "PAPER_FIT": "vsbench.training.pose_recipes",
    "CORRECTIONS": "vsbench.training.pose_recipes",
    "NO_CORRECTIONS": "vsbench.training.pose_recipes",
    "POSE_RECIPES": "vsbench.training.pose_recipes",
    "SWITCH_RECIPES": "vsbench.training.pose_recipes",
    "with_recipe": "vsbench.training.pose_recipes",
    "without_none": "vsbench.training.pose_recipes",
    "train_lsd_then_ssd": "vsbench.training.pose_recipes",
    "train_switch_networks": "vsbench.training.pose_recipes",
    "combined": "vsbench.training.pose_recipes",
    "JointRegression": "vsbench.training.joint",
    # meta-learning and freezing parts of a model
    "MAML": "vsbench.training.maml",
    "MetaTask": "vsbench.training.maml",
    "split_halves": "vsbench.training.maml",
    "MetaLearning": "vsbench.training.meta_module",
    "meta_loader": "vsbench.training.meta_module",
    "freeze": "vsbench.models.freeze",
    "unfreeze": "vsbench.models.freeze",
    "freeze_all_but": "vsbench.models.freeze",
    "frozen_names": "vsbench.models.freeze",
    # models
    "PairEncoder": "vsbench.models.modules",
    "PairModel": "vsbench.models.modules",
    "images_to_input": "vsbench.models.modules",
    "create_encoder": "vsbench.models.factory",
    "create_model": "vsbench.models.factory",
    "parameter_count": "vsbench.models.factory",
    "load_checkpoint": "vsbench.models.checkpoint",
    "save_checkpoint": "vsbench.models.checkpoint",
    "load_weights": "vsbench.models.checkpoint",
    # datasets
    "load_dataset": "vsbench.data.dataset",
    "combine_datasets": "vsbench.data.combine",
    "dataset_key": "vsbench.data.format",
    "make_spec": "vsbench.data.generate",
    "generate_dataset": "vsbench.data.generate",
    "scene_class": "vsbench.data.generate",
    # domain randomization helpers of scenes
    "degrade_image": "vsbench.scene_randomization",
    "factor_generators": "vsbench.scene_randomization",
    "gaussian_blur": "vsbench.scene_randomization",
    "random_colour": "vsbench.scene_randomization",
    "scatter": "vsbench.scene_randomization",
    # rendering helpers of MuJoCo scenes
    "open_renderer": "vsbench.rendering",
    "close_renderer": "vsbench.rendering",
    "set_lights": "vsbench.rendering",
    # geometry and metrics
    "inverse_label": "vsbench.geometry",
    "relative_pose_label": "vsbench.geometry",
    "make_pose": "vsbench.geometry",
    "theta_u_to_matrix": "vsbench.geometry",
    "integrate_twist": "vsbench.geometry",
    "pbvs_velocity": "vsbench.geometry",
    "sample_offsets": "vsbench.offsets",
    "start_offsets": "vsbench.servo.runner",
    "Moment": "vsbench.servo.perturbation",
    "photometric_error": "vsbench.servo.metrics",
    "pose_metrics": "vsbench.metrics",
    # suite results
    "MetricValue": "vsbench.suites.results",
}

__all__ = [
    "ARTIFACT_FILE",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "MODE_LSD",
    "MODE_NAMES",
    "MODE_SSD",
    "NO_MODE",
    "Backbone",
    "CellFunction",
    "Estimate",
    "EvalResult",
    "Executor",
    "Fusion",
    "Head",
    "Interrupted",
    "Method",
    "Motion",
    "Network",
    "NetworkPolicy",
    "Observation",
    "PlannedTraining",
    "PluginError",
    "Policy",
    "Profile",
    "Randomization",
    "Recipe",
    "Register",
    "Scene",
    "TrainResult",
    "TrainingSchedule",
    "UsageError",
    "VsbenchError",
    "WeightsNotFoundError",
    "__version__",
    "atomic_write",
    "content_key",
    "datasets_dir",
    "defaults_of",
    "fast_precision",
    "find_cached_file",
    "get_profile",
    "hookimpl",
    "load_networks",
    "load_part",
    "load_weights_file",
    "locked",
    "notice",
    "offset_pose",
    "plan_lsd_regressor",
    "plan_switch_networks",
    "vsbench_home",
    "weights_bytes",
    "widen_conv",
    "write_json_atomic",
    "write_text_atomic",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'vsbench.api' has no attribute '{name}'")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


if TYPE_CHECKING:
    pass
