"""terrainest.filters: pure Bayesian inference over arrays (numpy, scipy, filterpy).

Imports no physics and no classifier.
"""

__all__: list[str] = []
