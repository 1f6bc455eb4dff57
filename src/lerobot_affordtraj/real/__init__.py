"""Real arms: RGB-D perception shared by dataset enrichment and rollout, and the enrichment itself."""
