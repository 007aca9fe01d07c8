"""PPO imitation policies (MotionAug's physics corrector): a policy per class, trained on a
fresh stream of generated motions (stable-baselines3's PPO), and correction with a trained policy. See docs/ppo.md."""
from physaug.physics.ppo.correct import (PolicyBundle, PolicyCorrection, PolicyTrack, PPOTracker, correct_with_policy,
                                          load_policy, save_policy, track)
from physaug.physics.ppo.train import PPOConfig, TrainConfig, load_config, train

__all__ = ["PolicyBundle", "PPOTracker", "PolicyCorrection", "PolicyTrack", "correct_with_policy", "load_policy", "save_policy",
           "track", "PPOConfig", "TrainConfig", "load_config", "train"]
