"""Experiment configuration: one TOML file, a section per stage, every value checked on load.

By job: :mod:`~irl.config.fields` (field helpers), :mod:`~irl.config.sections` (the section schemas),
:mod:`~irl.config.validate` (types and values), :mod:`~irl.config.checks` (across sections) and
:mod:`~irl.config.load` (files, overrides, parameter files). The names below are the package's interface.
"""

from irl.config.load import apply_override, describe_keys, load_config, parse_value, section_toml
from irl.config.sections import (
    IMITATION_METHODS,
    JOINT_CONTROL_ENVS,
    PEER_ROUND_STEPS,
    SAME_LEARNER_METHODS,
    AgentConfig,
    Config,
)
from irl.config.validate import config_from_dict

__all__ = [
    "IMITATION_METHODS",
    "JOINT_CONTROL_ENVS",
    "PEER_ROUND_STEPS",
    "SAME_LEARNER_METHODS",
    "AgentConfig",
    "Config",
    "apply_override",
    "config_from_dict",
    "describe_keys",
    "load_config",
    "parse_value",
    "section_toml",
]
