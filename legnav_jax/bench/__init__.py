"""Benchmarks: ``python -m legnav_jax.bench {kinematic,ppo,dynamic,mpc}``."""
