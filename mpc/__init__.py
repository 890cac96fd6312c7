"""Model-based controllers behind the wbc controller protocol (installed as ``wbc.mpc``)."""

__all__: list[str] = []
