"""Gymnasium environments (optional extra ``wbc[rl]``)."""
