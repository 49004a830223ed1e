# envs: filled in by its owner
