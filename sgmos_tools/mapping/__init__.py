"""Static maps from labelled scans: fixed-origin voxel grid, PCD/PLY files, KTH map-cleaning scores, previews."""
