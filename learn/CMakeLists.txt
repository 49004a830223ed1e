# learn: filled in by its owner
