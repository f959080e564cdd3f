"""Benchmark scaffolding, not used by the planner: seeded synthetic scenes and a pure-Python RRT-Connect."""
