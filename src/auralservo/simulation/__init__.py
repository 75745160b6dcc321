"""Simulation: the unicycle robot, source trajectories, listeners, the steppable world,
the driver loop and the results of runs."""
