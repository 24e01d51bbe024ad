"""Headless pictures of stores (Pillow): a scan's range image with labels, a sequence's bird's-eye view."""

from __future__ import annotations

from .bev import bev_picture
from .frame import range_image_picture
from .labels import label_source

__all__ = ["bev_picture", "label_source", "range_image_picture"]
