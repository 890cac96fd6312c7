"""Model-based controllers behind the wbc controller protocol (installed as ``wbc.mpc``)."""

from .lqr import LqrController
from .zmp_preview import ZmpPreviewController

__all__ = ["LqrController", "ZmpPreviewController"]
