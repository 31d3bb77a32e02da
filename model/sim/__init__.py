"""Simulation: the compiled integrator, simulate(), the zero-input equilibrium and the
exact linearisation (modes, frequency response)."""
