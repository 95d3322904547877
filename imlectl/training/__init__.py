"""One training loop for every model family: EMA, checkpoints, resume, logging."""
