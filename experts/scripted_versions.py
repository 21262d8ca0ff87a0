"""The behaviour version of each scripted controller, by style name ("none": the plain reacher).

Bump a version with any change to what its controller does. The expert stage's parameter file carries
every version above 1, so a run folder made with the controller of before redoes its expert and its
demonstrations (and all that follows) instead of mixing the two. Imports nothing: the registry reads it.
"""

SCRIPTED_VERSIONS = {
    "none": 1,
    "above": 1,
    "avoid": 3,  # 2: out of the band at once (cb50dcb); 3: out sideways toward the goal, a nearer waypoint
}
