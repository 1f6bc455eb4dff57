"""Console commands (`affordtraj-*`)."""
