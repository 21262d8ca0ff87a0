"""Everything that touches the simulator and SB3: envs, experts, apprentices, rollouts, demo files."""

from common.xla_logs import quiet_cached_loads

quiet_cached_loads()
