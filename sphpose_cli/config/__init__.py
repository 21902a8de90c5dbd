"""The typed config tree: one dataclass per stage, one profile table, files and dotted overrides.

``tree.Config`` (data, seg, sphere, graph, model, loss, train) configures the pose network,
``tree.MnistConfig`` the rotated-MNIST experiment; ``profiles.PROFILE_TABLE`` is what the
``mini`` / ``small`` profiles change from the paper's defaults; ``load`` resolves profile <
file < ``--set`` and ``checks`` holds the value rules. Nothing here imports ``sphpose_cli.model``
(the model imports its sections from here).
"""

from sphpose_cli.config.checks import check_device
from sphpose_cli.config.load import (HASH_EXCLUDE, INFERENCE_KEYS, LEGACY_KEYS, RUN_KEYS, config_from_dict,
                                     config_hash, config_to_dict, load_config, parse_override, read_config_file,
                                     with_inference_overrides)
from sphpose_cli.config.profiles import PROFILE_TABLE, PROFILES
from sphpose_cli.config.sections import (MATCHINGS, SAMPLERS, SPHERE_GRIDS, DataConfig, GraphConfig, SegConfig,
                                         SphereConfig)
from sphpose_cli.config.tree import (SECTIONS, Config, LossConfig, MnistConfig, ModelConfig, TrainConfig,
                                     profile_config)

__all__ = ["HASH_EXCLUDE", "INFERENCE_KEYS", "LEGACY_KEYS", "MATCHINGS", "PROFILES", "SAMPLERS", "PROFILE_TABLE", "RUN_KEYS",
           "SECTIONS", "SPHERE_GRIDS", "Config", "DataConfig", "GraphConfig", "LossConfig", "MnistConfig",
           "ModelConfig", "SegConfig", "SphereConfig", "TrainConfig", "check_device", "config_from_dict",
           "config_hash", "config_to_dict", "load_config", "parse_override", "profile_config",
           "read_config_file", "with_inference_overrides"]
