"""pst in LeRobot: its problem spaces as processor steps, its rust-pusht as an env (``--env.type=pst``).

LeRobot's CLIs import every installed distribution named ``lerobot_env_*``
(`lerobot.utils.import_utils.register_third_party_plugins`); importing this package registers
the env config ``pst`` with LeRobot, the gym id ``lerobot_env_pst/rust-pusht`` with gymnasium
and the processor steps ``pst_problem_space_observation`` / ``pst_problem_space_action`` with
`ProcessorStepRegistry`, so that a policy saved with them loads again. docs/LEROBOT.md.
"""

from lerobot_env_pst.env import PstEnv, PstPushTEnv
from lerobot_env_pst.pipelines import make_processors
from lerobot_env_pst.processor import (
    ACTION_STEP,
    OBSERVATION_STEP,
    ProblemSpaceActionStep,
    ProblemSpaceObservationStep,
    connect,
    input_features,
)

__all__ = [
    "ACTION_STEP",
    "OBSERVATION_STEP",
    "ProblemSpaceActionStep",
    "ProblemSpaceObservationStep",
    "PstEnv",
    "PstPushTEnv",
    "connect",
    "input_features",
    "make_processors",
]
