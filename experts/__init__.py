"""Everything that touches the simulator and SB3: envs, experts, apprentices, rollouts, demo files."""
