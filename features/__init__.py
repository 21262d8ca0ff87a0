"""Goal-relative feature maps phi(achieved_goal, desired_goal) -> [0, 1]^k, their expectations, and the
linear reward w . phi built on them.

Depends on numpy only, so the IRL maths can be tested without a simulator.
"""

from features.expectations import FeatureExpectations, estimate_feature_expectations
from features.maps import FEATURE_MAPS, FeatureMap, UnknownFeatureMapError, get_feature_map
from features.reward import LinearReward

__all__ = [
    "FEATURE_MAPS",
    "FeatureExpectations",
    "FeatureMap",
    "LinearReward",
    "UnknownFeatureMapError",
    "estimate_feature_expectations",
    "get_feature_map",
]
