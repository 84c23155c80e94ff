"""The built-in procedural motion library: rig solvers, balance planning, families."""
