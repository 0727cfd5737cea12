"""Measured data -> what the simulator gets wrong, its cause, an extended model, the gain.

The analysis writes an :class:`~legnav_jax.actuation.ExtendedModel` as ``model.json``;
training loads it with :func:`legnav_jax.actuation.load`, which needs none of this
package. The measured-log format is :mod:`legnav_jax.velocity_log`.
"""

from legnav_jax.discrepancy.analyze import Analysis, analyze, base_model, split, write_report
from legnav_jax.discrepancy.diagnose import (
    Diagnosis,
    DiagnosisConfig,
    Effect,
    Test,
    diagnose,
    holm,
)
from legnav_jax.discrepancy.fit import DOF, EFFECTS, fit_axis
from legnav_jax.discrepancy.gain import heldout, integrate, pose_error, scores, twist_from_poses
from legnav_jax.discrepancy.model import (
    AXES,
    KIND,
    MAX_DELAY,
    AxisParams,
    ExtendedModel,
    ExtendedState,
    predict_mean,
    predict_scale,
    sample,
)
from legnav_jax.discrepancy.synth import CommandConfig, EffectSpec, commands, synth
from legnav_jax.velocity_log import COLUMNS, Log, log_from_arrays, read_log, write_log

__all__ = [
    "AXES",
    "COLUMNS",
    "DOF",
    "EFFECTS",
    "KIND",
    "MAX_DELAY",
    "Analysis",
    "AxisParams",
    "CommandConfig",
    "Diagnosis",
    "DiagnosisConfig",
    "Effect",
    "EffectSpec",
    "ExtendedModel",
    "ExtendedState",
    "Log",
    "Test",
    "analyze",
    "base_model",
    "commands",
    "diagnose",
    "fit_axis",
    "heldout",
    "holm",
    "integrate",
    "log_from_arrays",
    "pose_error",
    "predict_mean",
    "predict_scale",
    "read_log",
    "sample",
    "scores",
    "split",
    "synth",
    "twist_from_poses",
    "write_log",
    "write_report",
]
