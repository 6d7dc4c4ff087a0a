"""pst.envs: gymnasium envs. Registrations use entry-point strings, so importing this package
loads no simulator (MuJoCo in particular) until an env is made."""

import gymnasium as _gym

# PushT in Rust (pst.envs.pusht): it truncates itself at its horizon.
_gym.register(id="pst/RustPushT-v0", entry_point="pst.envs.pusht:RustPushTEnv")

# Meta-World tasks (pst.envs.metaworld): entry points as strings, so that importing pst.envs
# does not import MuJoCo. Both envs truncate themselves at their task's horizon.
_gym.register(id="pst/MetaWorldPickPlace-v0", entry_point="pst.envs.metaworld.pickplace:MetaWorldPickPlaceEnv")
_gym.register(id="pst/MetaWorldAssembly-v0", entry_point="pst.envs.metaworld.assembly:MetaWorldAssemblyEnv")
# The paper's real-robot PushT on a simulated ALOHA arm (pst.envs.aloha_pusht); it truncates itself.
_gym.register(id="pst/AlohaPushT-v0", entry_point="pst.envs.aloha_pusht:AlohaPushTEnv")

from pst.envs.pusht import PushTExpert, RustPushTEnv, RustPushTVec, sample_initial_poses  # noqa: E402

__all__ = ["PushTExpert", "RustPushTEnv", "RustPushTVec", "sample_initial_poses"]
