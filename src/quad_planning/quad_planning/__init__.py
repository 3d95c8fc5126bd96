"""Grid planners, path pruning and roadmaps."""
