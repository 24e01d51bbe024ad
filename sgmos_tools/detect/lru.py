"""Small LRU caches guarded by one lock, for objects that several threads read scans through at once."""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any


class LockedLru:
    """`_cached` / `_keep` over OrderedDict caches of a subclass, all guarded by its ``_lock``."""

    _lock: threading.Lock

    def _cached(self, cache: OrderedDict, key: Any) -> Any:
        """An LRU cache's entry (None when missing), marked as just used."""
        with self._lock:
            hit = cache.get(key)
            if hit is not None:
                cache.move_to_end(key)
            return hit

    def _keep(self, cache: OrderedDict, key: Any, value: Any, size: int) -> None:
        """Put an entry into an LRU cache of ``size`` entries, dropping the oldest beyond it."""
        with self._lock:
            cache[key] = value
            cache.move_to_end(key)
            while len(cache) > size:
                cache.popitem(last=False)
