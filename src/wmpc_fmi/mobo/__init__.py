"""Constrained multi-objective Bayesian optimisation of the NMPC weights θ and the reduction of its
Pareto fronts to the catalog of safe weight sets (section IV of the paper)."""
