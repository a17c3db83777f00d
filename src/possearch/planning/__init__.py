"""Choosing the next action: the planner interface and the planners."""
