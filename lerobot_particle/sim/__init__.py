"""Simulation glue (the edge of the house): human demonstrations from ``gym_pour`` turned into
raw particle-track datasets through a simulated tracker with an honest noise model."""
