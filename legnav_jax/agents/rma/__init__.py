"""RMA's learned parts in training: the PPO network of phase 1 (base policy with the
environment-factor encoder, or the robust baseline without), the phase-2 adaptation
module's regression, and the trained policies as policy functions. The networks
themselves are :mod:`legnav_jax.control.rma`'s, which the deployed controller runs."""
