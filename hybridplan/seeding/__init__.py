"""The seeding stage: OMPL plans from distinct homotopy classes, the lattice's Pareto-optimal grid paths, their
fits, and "auto" control-point counts."""
