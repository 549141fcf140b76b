"""Datasets of image pairs: format, generation, cache, loading."""
