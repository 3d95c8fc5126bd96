"""Evaluation of flights: summaries, reports, plots, scenario harnesses, the comparison."""
