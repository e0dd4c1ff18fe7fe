"""Fusion strategies (thesis 3.3.3 a, c; fig. 3.7 and 3.8)."""

from framework.fusion.base import FusionConfig, FusionStep, FusionStrategy
from framework.fusion.global_grid import GlobalGridFusion
from framework.fusion.opinion_pool import OpinionPoolFusion

__all__ = ["FusionConfig", "FusionStep", "FusionStrategy", "GlobalGridFusion", "OpinionPoolFusion"]
