"""What a path is and what it costs: the grid and its fields, exact clearance, the curves, the cell walk, the
objectives every stage scores with, and metrics of fronts (README: How the code is laid out)."""
