"""Functional environments: State, motion backends, wrappers."""

from legnav_jax.envs.types import Env, Motion, MotionBackend, State

__all__ = ["Env", "Motion", "MotionBackend", "State"]
