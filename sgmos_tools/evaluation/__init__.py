"""Scores: moving-object segmentation (mos: IoU, precision, recall from a confusion count) and map cleaning
(map: the KTH benchmark's SA / DA / AA)."""
