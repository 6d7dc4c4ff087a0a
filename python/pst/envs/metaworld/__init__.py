"""pst's Meta-World tasks: PickPlace with a cube and Assembly with a random tool pose and a
commanded gripper yaw. Importing this package imports MuJoCo and Meta-World."""

from pst.envs.metaworld.assembly import MetaWorldAssemblyEnv
from pst.envs.metaworld.pickplace import MetaWorldPickPlaceEnv

__all__ = ["MetaWorldAssemblyEnv", "MetaWorldPickPlaceEnv"]
