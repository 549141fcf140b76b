"""Encoders (backbone × fusion design), heads and the models made of them."""
