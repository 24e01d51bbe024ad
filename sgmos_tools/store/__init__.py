"""The sequence store: one folder per sequence holding everything later commands need.

Layout (format version 1)::

    STORE/manifest.json          format, version, sensor, source, parameters, poses source, per-scan sizes
    STORE/range/NNNNNN.npy       (5, H, W) float32 range image (range, x, y, z, intensity; empty: range -1)
    STORE/index/NNNNNN.npy       (H, W) int32 pixel -> point index (-1 empty)
    STORE/pixels/NNNNNN.npy      (2, N) int16 row and column of every point (-1: invalid point)
    STORE/points/NNNNNN.bin      raw points (KITTI .bin layout), unless the manifest references KITTI files
                                 (then only the scans preprocess filtered, which take precedence)
    STORE/point_times/NNNNNN.npy per-point time in seconds relative to the scan stamp (when the source has it
                                 and they are usable: none for a scan whose times were dropped)
    STORE/raw_points/NNNNNN.bin  the points before deskewing, when preprocess deskewed them (points/ is deskewed)
    STORE/labels/NNNNNN.label    ground truth (SemanticKITTI raw uint32), when the source has it
    STORE/poses.npy, poses.txt   (N, 4, 4) LiDAR-frame poses, and the same in KITTI text form
    STORE/poses.tum              the same poses with the scan times in TUM format (for evo)
    STORE/times.npy              (N,) scan times in seconds
    STORE/predictions/           written by `segment` (NNNNNN.label, 9 static / 251 moving)
    STORE/residuals/NNNNNN.npy   (N, H, W) float32 LMNet residual images, by `preprocess --residuals N`
                                 (residuals.py; the manifest's ``residuals`` entry says N and when they apply)
    STORE/digests.jsonl          size and CRC-32 of every file as written (files.py; predictions/ has its own);
                                 the manifest's ``digests`` entry names it. Checked by every read and by verify.py
    STORE/writer.lock            the writer lock (lock.py): flock-ed by the one process writing the store

Per-scan .npy files are written atomically and memory-map on read, which gives training random access to any
scan at no parsing cost, lets a resumed run see exactly which scans are complete (the range image is written last),
and keeps the format readable with nothing but numpy.
"""

from __future__ import annotations

from .manifest import MANIFEST, STORE_FORMAT, STORE_VERSION, params_digest, read_manifest, scan_name, update_manifest
from .reader import SequenceStore, StoreScan, open_store
from .writer import ScanRecord, StoreWriter

__all__ = [
    "MANIFEST",
    "STORE_FORMAT",
    "STORE_VERSION",
    "ScanRecord",
    "SequenceStore",
    "StoreScan",
    "StoreWriter",
    "open_store",
    "params_digest",
    "read_manifest",
    "scan_name",
    "update_manifest",
]
