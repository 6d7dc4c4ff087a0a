"""pst.envs"""

# Meta-World tasks (pst.envs.metaworld): entry points as strings, so that importing pst.envs
# does not import MuJoCo. Both envs truncate themselves at their task's horizon.
import gymnasium as _gym  # noqa: E402

_gym.register(id="pst/MetaWorldPickPlace-v0", entry_point="pst.envs.metaworld.pickplace:MetaWorldPickPlaceEnv")
_gym.register(id="pst/MetaWorldAssembly-v0", entry_point="pst.envs.metaworld.assembly:MetaWorldAssemblyEnv")
