"""Encoders (backbone × fusion design), heads and the models made of them."""

from vsbench.models.factory import create_encoder, create_model, parameter_count

__all__ = ["create_encoder", "create_model", "parameter_count"]
