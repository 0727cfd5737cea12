"""The safety advisor (seed 001, section 2): a collision detector and a fall predictor on
the proprioceptive history, their self-supervised labels from MJX rollouts, training, and
the runtime logic that slows the robot and marks felt obstacles on the navigation map."""

from legnav_jax.safety.heads import FULL, LIGHT, FeatureStats, HeadConfig, SafetyHead
from legnav_jax.safety.labels import FALL_HORIZON, Labels, label_batch, label_episode

__all__ = [
    "FALL_HORIZON",
    "FULL",
    "LIGHT",
    "FeatureStats",
    "HeadConfig",
    "Labels",
    "SafetyHead",
    "label_batch",
    "label_episode",
]
