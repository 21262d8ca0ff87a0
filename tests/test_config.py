import numpy as np
import pytest

from common.errors import UserError
from irl.config import Config, apply_override, load_config
from tests.conftest import CONFIGS


@pytest.mark.parametrize("name", sorted(p.name for p in CONFIGS.glob("*.toml")))
def test_shipped_configs_are_valid(name):
    config = load_config(CONFIGS / name)
    assert config.run.horizon == 50 and config.run.env_id == "PandaReach-v3"


def test_defaults_round_trip_through_toml(write_config):
    config = Config()
    assert load_config(write_config(config.to_toml())) == config


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[expert]\nalgo = 'ppo'", "expert.algo = 'ppo' is invalid; expected one of td3, ddpg, sac, tqc"),
        ("[apprentice]\nbackend = 'jax'", "apprentice.backend = 'jax' is invalid; expected one of sb3, sbx"),
        ("[apprentice]\ntrain_freq = 0", "apprentice.train_freq = 0 is invalid"),
        (
            "[apprentice]\nalgo = 'crossq'",
            "apprentice.algo = 'crossq' is not a learner of apprentice.backend = 'sb3' (it has td3, ddpg, "
            "sac, tqc); set apprentice.backend = 'sbx'",
        ),
        ("[apprentice]\nbackend = 'sbx'\n[transfer]\nalgo = 'ddpg'", "transfer.algo = 'ddpg' is not a"),
        (
            "[apprentice]\nbackend = 'sbx'\n[transfer]\njoint_algo = 'ddpg'",
            "transfer.joint_algo = 'ddpg' is not",
        ),
        (
            "[transfer]\njoint_target_entropy_per_dim = -2\nalgo = 'td3'",
            "transfer.joint_target_entropy_per_dim is an entropy target, and 'td3', the learner in joint",
        ),
        (
            "[transfer]\njoint_initial_entropy_coef = 0.1\nalgo = 'td3'",
            "transfer.joint_initial_entropy_coef is an entropy coefficient, and 'td3', the learner in joint",
        ),
        (
            "[transfer]\njoint_initial_entropy_coef = 0",
            "transfer.joint_initial_entropy_coef = 0.0 is invalid",
        ),
        (
            "[transfer]\njoint_hold_margin = 0.05",
            "transfer.joint_hold_margin = 0.05 is a margin of joint_hold, which is off; set transfer.",
        ),
        (
            "[transfer]\njoint_hold = true\njoint_hold_margin = 1",
            "transfer.joint_hold_margin = 1.0 is invalid",
        ),
        (
            "[transfer]\njoint_target_entropy_per_dim = 0",
            "transfer.joint_target_entropy_per_dim = 0.0 is invalid",
        ),
        (
            "[transfer]\njoint_algo = 'ppo'",
            "transfer.joint_algo = 'ppo' is invalid; expected '' or one of td3",
        ),
        ("[expert]\nbackend = 'sbx'\nalgo = 'ddpg'", "expert.algo = 'ddpg' is not a learner of expert."),
        ("[run]\nenv_id = 'CartPole-v1'", "run.env_id = 'CartPole-v1' is invalid"),
        ("[expert]\ntimesteps = 0", "expert.timesteps = 0 is invalid; expected an integer >= 1"),
        ("[demos]\nepisodes = -5", "demos.episodes = -5 is invalid"),
        ("[features]\ngamma = 1.0", "features.gamma = 1.0 is invalid; expected a number in (0, 1)"),
        ("[irl]\nepsilon = 0", "irl.epsilon = 0.0 is invalid"),
        ("[apprentice]\nstop_gap = -0.1", "apprentice.stop_gap = -0.1 is invalid; expected a number >= 0"),
        ("[irl]\nmethods = ['maxent']", "irl.methods = ['maxent'] is invalid"),
        ("[irl]\nmixture = 'best'", "irl.mixture = 'best' is invalid; expected one of nearest, best-within"),
        ("[irl]\nmethods = ['mwal', 'mwal']", "irl.methods = ['mwal', 'mwal'] is invalid"),
        ("[features]\nmap = 'xyz'", "features.map = 'xyz' is invalid; expected one of reach_rbf"),
        ("[expert]\ntimesteps = 'lots'", "expert.timesteps = 'lots' has the wrong type"),
        ("[expert]\ntimesteps = 1.5", "has the wrong type"),
        ("[expert]\nlearning_starts = true", "has the wrong type"),
        ("[expert]\nspeed = 3", "unknown key expert.speed"),
        ("[training]\nx = 1", "unknown section [training]"),
        ("run = 3", "[run] must be a table"),
        ("[run\nseed = 1", "is not valid TOML"),
        ("[demos]\ngoal_region = 'y > 0'", "demos.goal_region = 'y > 0' is invalid; expected 'none' or like"),
        ("[demos]\ngoal_region = 'y >= 0.2'", "demos.goal_region = 'y >= 0.2' leaves (almost) no goal"),
        ("[transfer]\nenvs = ['PandaPush-v3']", "the goal space of 'PandaPush-v3' is not that"),
        ("[transfer]\nenvs = []", "transfer.envs = [] is invalid"),
        ("[bc]\nvalidation_fraction = 1.0", "bc.validation_fraction = 1.0 is invalid"),
        ("[transfer]\nfresh = false", "transfer.fresh = false leaves only the fine-tunes"),
    ],
)
def test_bad_values_name_key_value_and_what_is_allowed(write_config, text, message):
    with pytest.raises(UserError) as info:
        load_config(write_config(text))
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_overrides_parse_toml_or_bare_words(write_config):
    config = load_config(
        write_config(""), ["expert.algo=ddpg", "demos.episodes=7", "irl.methods=['projection']"]
    )
    assert (config.expert.algo, config.demos.episodes, config.irl.methods) == ("ddpg", 7, ["projection"])
    assert load_config(write_config(""), ["irl.methods=[]"]).irl.methods == []  # the baselines alone
    with pytest.raises(UserError, match="section.key=value"):
        apply_override({}, "episodes=3")


def test_a_goal_region_with_the_style_must_still_hold_goals(write_config):
    """The above style resamples goals above 0.14 m: a region of only higher goals leaves none."""
    text = "[expert]\nstyle = 'above'\n[features]\nmap = 'reach_above'\n[demos]\ngoal_region = 'z >= 0.2'"
    with pytest.raises(UserError, match="leaves \\(almost\\) no goal"):
        load_config(write_config(text))
    config = load_config(write_config(text.replace("z >= 0.2", "z <= 0.1")))
    keep = config.demo_goal_filter()
    assert keep(np.array([0.0, 0.0, 0.05])) and not keep(np.array([0.0, 0.0, 0.12]))


def test_the_configs_learner_table_is_the_learner_registrys():
    """irl.config keeps its own copy (it must not import torch) of what experts.learners builds."""
    from experts import learners
    from irl.config.sections import ENTROPY_ALGORITHMS, LEARNER_ALGOS, RL_ALGOS

    assert LEARNER_ALGOS == {"sb3": learners.SB3_ALGOS, "sbx": learners.SBX_ALGOS}
    assert set(RL_ALGOS) == set(learners.SB3_ALGOS) | set(learners.SBX_ALGOS)
    assert ENTROPY_ALGORITHMS == learners.ENTROPY_ALGORITHMS
