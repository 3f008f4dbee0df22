"""Figures: time histories of one run and the stochastic figures (densities, moments, extreme values)."""
