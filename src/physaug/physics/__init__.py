"""Physics: the batched MuJoCo simulator, the imitation environments and the reward (see docs/humanoid.md)."""
from physaug.physics.rewards import humanoid_reward, imitation_reward
from physaug.physics.sim import Simulator

__all__ = ["Simulator", "imitation_reward", "humanoid_reward", "ImitationEnv", "BatchedImitationEnv"]


def __getattr__(name):  # the environments import gymnasium lazily
    if name in ("ImitationEnv", "BatchedImitationEnv"):
        from physaug.physics import env

        return getattr(env, name)
    raise AttributeError(name)
