"""Evaluation: the direction benchmark (runner, statistics, plots, tables, seed aggregation)."""
