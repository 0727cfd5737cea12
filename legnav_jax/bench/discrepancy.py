"""``python -m legnav_jax.bench discrepancy``: fitted actuation-model throughput."""

from legnav_jax.discrepancy.bench import main

__all__ = ["main"]
