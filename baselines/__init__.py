"""Optimal-control baselines: the LGL pseudospectral optimum and the LQR tracker."""
