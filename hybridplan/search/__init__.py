"""The search: NSGA-II (or NSGA-III) through pymoo, from a seeded or random population."""
