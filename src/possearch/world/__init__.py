"""The simulated world: the grid and its mask, the sensor and its truth, motion, targets."""
