"""Plant simulator: integrator, low-level attitude loop, sensors, disturbances, runner and log."""
