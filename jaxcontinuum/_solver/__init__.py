"""Solvers shared by every model: Newton, Broyden, Levenberg-Marquardt."""
