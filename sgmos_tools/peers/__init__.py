"""Other published methods behind our interface (peers), for comparison on the same stores: DUFOMap."""

from .dufomap import DufomapLabeller, DufomapParams, dufomap_version, load_dufomap

__all__ = ["DufomapLabeller", "DufomapParams", "dufomap_version", "load_dufomap"]
