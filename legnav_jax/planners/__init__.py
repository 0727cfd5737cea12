"""Scripted planners that produce PointNav actions: the geodesic oracle (and, to come, the
visual planner with PD heading control and the discrete planner). Each is a policy
function, registered in :mod:`legnav_jax.planners.registry`."""
