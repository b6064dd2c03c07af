"""wheelarm_sim: the plant in place of the hardware (nonlinear model, sensors, clock)."""
