"""Simulation: the fleet's closed loop, RK4, the delay history, the Trajectory record."""
