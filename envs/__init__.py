"""Worlds for hfa-marl: the foraging testbed."""
