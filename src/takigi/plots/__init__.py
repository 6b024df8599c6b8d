"""Plots (matplotlib, Agg backend): figures people would rather look at than read."""

import matplotlib

matplotlib.use("Agg")
