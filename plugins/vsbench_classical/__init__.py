"""Builtin plugin: classical visual servoing on the same episodes as the learned methods.

``dvs`` (photometric visual servoing), ``pbvs_features`` (PBVS from feature matches and PnP,
OpenCV) and ``cnn_dvs`` (lsd_only's CNN far from the goal, DVS near it). It imports only
``vsbench.api``.
"""

from vsbench.api import Register, hookimpl


@hookimpl
def register_methods(register: Register) -> None:
    from vsbench_classical.cnn_dvs import CnnDvs
    from vsbench_classical.dvs import Dvs
    from vsbench_classical.features import PbvsFeatures

    for method in (Dvs, PbvsFeatures, CnnDvs):
        register(method.name, method)


def _trains_nothing(settings: object, *, profile: object, seed: int) -> list:
    return []


@hookimpl
def register_training_plans(register: Register) -> None:
    from vsbench.api import plan_lsd_regressor

    register("cnn_dvs", plan_lsd_regressor)  # its far expert is lsd_only's LSD regressor
    register("dvs", _trains_nothing)
    register("pbvs_features", _trains_nothing)
