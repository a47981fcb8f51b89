"""Worlds the trials can run in besides the kinematic simulator (see DESIGN.md: a world is a
plant and a sensor). `mowerlib.world.mujoco` is the independent "hardware" world."""
