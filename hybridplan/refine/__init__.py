"""The refinement stage: exact-gradient descent of the front (the default) or CasADi/IPOPT steps."""
