"""MAP posing: constraints with their Jacobians, the solver and its search, sketches, feedback."""
