"""Plots, animations and summaries of runs and of the method."""
