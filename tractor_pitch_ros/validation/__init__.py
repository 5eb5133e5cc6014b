"""Validation tools that stand outside the estimator and the project's simulator."""
