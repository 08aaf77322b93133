"""hybridplan: multi-objective path planning with spline paths, NSGA-II, OMPL seeding and CasADi refinement."""

__version__ = "0.1.0"
