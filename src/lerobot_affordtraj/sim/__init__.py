"""Simulation: the synthetic test scene env and the ManiSkill3 adapter (heavy imports stay inside)."""
