"""The physical world: quadrotor airframe, physics backends, low-level control,
airspace and the swarm the environment sees (:class:`~hetnet_uav.sim.swarm.QuadSwarm`)."""
