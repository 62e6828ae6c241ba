"""vril from Python: the ten manipulation tasks of vril as Gymnasium environments.

``import vril`` registers one environment id per task (``vril/Reaching-v0``,
``vril/Grasping-v0``, ...; ``vril.ENV_IDS`` lists them), so::

    import gymnasium as gym
    import vril

    env = gym.make("vril/Grasping-v0")
    obs, info = env.reset(seed=3, options={"split": "test"})

``gym.make("vril:vril/Grasping-v0")`` imports the package itself. (Gymnasium 1.x has no
plugin entry point that loads packages on its own: registration happens on import.)
"""

from vril._native import __version__, task_info, tasks
from vril.dataset import Dataset, read_dataset, read_episode
from vril.envs import ENV_IDS, VrilEnv, env_id, register_envs
from vril.evaluation import evaluate

register_envs()

__all__ = [
    "ENV_IDS",
    "Dataset",
    "VrilEnv",
    "__version__",
    "env_id",
    "evaluate",
    "read_dataset",
    "read_episode",
    "register_envs",
    "task_info",
    "tasks",
]
