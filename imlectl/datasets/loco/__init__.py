"""D4RL-style locomotion datasets regenerated from behaviour policies, and D4RL's normalised score."""

from imlectl.datasets.loco.generate import generate_loco, make_env, write_loco_dataset
from imlectl.datasets.loco.policy import Actor, default_policies_dir, load_actor
from imlectl.datasets.loco.scores import episode_returns, normalized_score

__all__ = [
    "Actor",
    "default_policies_dir",
    "episode_returns",
    "generate_loco",
    "load_actor",
    "make_env",
    "normalized_score",
    "write_loco_dataset",
]
