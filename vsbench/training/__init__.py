"""Training: Lightning modules and the training loop."""
