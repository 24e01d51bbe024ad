"""Readers and writers of LiDAR data formats; each reader has a writer beside it."""
