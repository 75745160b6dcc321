"""Experiments: the scenario schema, building a run from a scenario, the built-in scenarios."""
