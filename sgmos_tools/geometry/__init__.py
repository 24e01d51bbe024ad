"""Rigid transforms of point clouds and poses (4x4 homogeneous, float64)."""

from .transforms import invert, relative_pose, transform_points

__all__ = ["invert", "relative_pose", "transform_points"]
