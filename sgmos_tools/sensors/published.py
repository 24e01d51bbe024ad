"""Published beam tables of the sensor presets with beams (sensors.py builds the presets from them).

Sources, cited per table: Velodyne user manuals (HDL-64E S2, VLP-16, VLP-32C), the ROS velodyne driver's VLS-128
calibration (ros-drivers/velodyne), Hesai's Pandar40P driver tables
(HesaiTechnology/HesaiLidar_General_SDK, src/PandarGeneralRaw/src/pandarGeneral_internal.cc), and Ouster sensor
metadata as written by the Ouster SDK (ouster-lidar/ouster-sdk test data, BSD-3-Clause). Velodyne and Hesai give
per-laser azimuth offsets clockwise (their azimuth grows clockwise); ours grow counter-clockwise, hence the sign
flip in :func:`velodyne_table`. Ouster's ``beam_azimuth_angles`` are likewise negated (checked against the real
OS-1-128 frames in ../shared/data, whose points come from the SDK's XYZLut).
"""

from __future__ import annotations

import numpy as np

from .beam_table import BeamTable, from_laser_order

# HDL-64E S2 (KITTI): two blocks of 32 lasers, upper +2.0 to -8.33 deg (1/3 deg steps), lower -8.83 to -24.33
# deg (1/2 deg steps), as the manual gives the nominal layout and KITTI papers cite it. The per-unit db.xml
# corrections of KITTI's unit are not published with the data (the points are already corrected), so the
# azimuth offsets are the nominal 0. 2083 firings per turn at 10 Hz.
HDL64E_ELEVATION = tuple(np.round(np.concatenate([np.linspace(2.0, -8.33, 32), np.linspace(-8.83, -24.33, 32)]), 4))

# VLP-16 user manual: laser id 0..15 elevations; lasers fire 2.304 us apart, a firing sequence every 55.296 us
# (1808 columns per turn at 10 Hz); no azimuth offsets.
VLP16_ELEVATION = (-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15)
VLP16_TIME_US = tuple(2.304 * k for k in range(16))

# VLP-32C user manual (laser id order): elevation and azimuth offset (deg); lasers fire in pairs 2.304 us apart.
VLP32C_ELEVATION = (
    -25,
    -1,
    -1.667,
    -15.639,
    -11.31,
    0,
    -0.667,
    -8.843,
    -7.254,
    0.333,
    -0.333,
    -6.148,
    -5.333,
    1.333,
    0.667,
    -4,
    -4.667,
    1.667,
    1,
    -3.667,
    -3.333,
    3.333,
    2.333,
    -2.667,
    -3,
    7,
    4.667,
    -2.333,
    -2,
    15,
    10.333,
    -1.333,
)
VLP32C_AZIMUTH = (
    1.4, -4.2, 1.4, -1.4, 1.4, -1.4, 4.2, -1.4, 1.4, -4.2, 1.4, -1.4, 4.2, -1.4, 4.2, -1.4,
    1.4, -4.2, 1.4, -4.2, 4.2, -1.4, 1.4, -1.4, 1.4, -1.4, 1.4, -4.2, 4.2, -1.4, 1.4, -1.4,
)  # fmt: skip
VLP32C_TIME_US = tuple(2.304 * (k // 2) for k in range(32))

# Hesai Pandar40P (lines 1..40): nominal elevation and horizontal azimuth offset maps and the laser firing time
# offsets (us) of HesaiLidar_General_SDK's pandarGeneral_internal.cc; 0.2 deg columns at 10 Hz.
PANDAR40P_ELEVATION = (
    15, 11, 8, 5, 3, 2, 1.67, 1.33, 1, 0.67, 0.33, 0, -0.33, -0.67, -1, -1.33, -1.66, -2, -2.33, -2.67,
    -3, -3.33, -3.67, -4, -4.33, -4.67, -5, -5.33, -5.67, -6, -7, -8, -9, -10, -11, -12, -13, -14, -19, -25,
)  # fmt: skip
PANDAR40P_AZIMUTH = (
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    3.125,
    -5.208,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
    -1.042,
)
PANDAR40P_TIME_US = (
    42.22, 28.47, 16.04, 3.62, 45.49, 31.74, 47.46, 54.67, 20.62, 33.71, 40.91, 8.19, 20.62, 27.16, 50.73, 8.19,
    14.74, 36.98, 45.49, 52.7, 23.89, 31.7447, 38.95, 11.47, 18.65, 25.19, 48.76, 6.23, 12.77, 35.01, 21.92, 9.5,
    43.52, 29.77, 17.35, 4.92, 42.22, 28.47, 16.04, 3.62,
)  # fmt: skip

# Velodyne VLS-128 (Alpha Prime): ros-drivers/velodyne velodyne_pointcloud/params/VLS128.yaml (BSD-3-Clause),
# commit 29abd0e, ``vert_correction`` / ``rot_correction`` per laser_id in radians, here in degrees (3 decimals).
# The driver's rot_correction is the negated manual offset (its VeloView-VLP-32C.yaml has -1.4 deg for laser 0,
# the manual +1.4), so the clockwise offsets below are -rot_correction: they repeat every 8 lasers (a firing
# group). Timing from the same driver (rawdata.h / rawdata.cc unpack_vls128): 8 lasers fire together, a group
# every 2.665 us, one idle group slot after group 8, a firing sequence every 53.3 us: 1876 per turn at 10 Hz,
# 1872 columns here (the nearest multiple of 16). 245 m: Velodyne's Alpha Prime datasheet range.
VLS128_SOURCE = "ros-drivers/velodyne velodyne_pointcloud/params/VLS128.yaml (commit 29abd0e)"
VLS128_ELEVATION = (
    -11.742, -1.99, 3.4, -5.29, -0.78, 4.61, -4.08, 1.31, -6.5, -1.11, 4.28, -4.41, 0.1, 6.48, -3.2, 2.19, -3.86,
    1.53, -9.244, -1.77, 2.74, -5.95, -0.56, 4.83, -2.98, 2.41, -6.28, -0.89, 3.62, -5.07, 0.32, 7.58, -0.34, 5.18,
    -3.64, 1.75, -25, -2.43, 2.96, -5.73, 0.54, 9.7, -2.76, 2.63, -7.65, -1.55, 3.84, -4.85, 3.18, -5.51, -0.12,
    5.73, -4.3, 1.09, -16.042, -2.21, 4.06, -4.63, 0.76, 15, -3.42, 1.97, -6.85, -1.33, -5.62, -0.23, 5.43, -3.53,
    0.98, -19.582, -2.32, 3.07, -4.74, 0.65, 11.75, -2.65, 1.86, -7.15, -1.44, 3.95, -2.1, 3.29, -5.4, -0.01, 4.5,
    -4.19, 1.2, -13.565, -1.22, 4.17, -4.52, 0.87, 6.08, -3.31, 2.08, -6.65, 1.42, -10.346, -1.88, 3.51, -6.06,
    -0.67, 4.72, -3.97, 2.3, -6.39, -1, 4.39, -5.18, 0.21, 6.98, -3.09, 4.98, -3.75, 1.64, -8.352, -2.54, 2.85,
    -5.84, -0.45, 8.43, -2.87, 2.52, -6.17, -1.66, 3.73, -4.96, 0.43,
)  # fmt: skip
VLS128_GROUP_AZIMUTH = (6.354, 4.548, 2.732, 0.911, -0.911, -2.732, -4.548, -6.354)
VLS128_AZIMUTH = tuple(VLS128_GROUP_AZIMUTH[k % 8] for k in range(128))
VLS128_TIME_US = tuple(2.665 * (k // 8 + k // 64) for k in range(128))

# ouster-lidar/ouster-sdk tests/metadata/2_1_2_os1-991913000010-64.json (OS-1-64, firmware 2.1.2)
OS1_64_SOURCE = "ouster-lidar/ouster-sdk tests/metadata/2_1_2_os1-991913000010-64.json (OS-1-64, firmware 2.1.2)"
OS1_64_ALTITUDE = (
    16.729, 16.118, 15.543, 14.995, 14.526, 13.937, 13.381, 12.837, 12.378, 11.801, 11.251, 10.704, 10.251, 9.693,
    9.138, 8.603, 8.149, 7.594, 7.049, 6.513, 6.056, 5.504, 4.961, 4.419, 3.967, 3.424, 2.881, 2.328, 1.88, 1.337,
    0.787, 0.239, -0.205, -0.756, -1.39, -1.854, -2.3, -2.839, -3.386, -3.935, -4.391, -4.929, -5.472, -6.028,
    -6.471, -7.02, -7.563, -8.116, -8.572, -9.112, -9.66, -10.227, -10.687, -11.226, -11.777, -12.35, -12.807,
    -13.347, -13.902, -14.49, -14.968, -15.504, -16.078, -16.679
)  # fmt: skip
OS1_64_AZIMUTH = (
    3.073, 0.904, -1.261, -3.384, 3.048, 0.9, -1.235, -3.335, 3.029, 0.915, -1.2, -3.301, 3.026, 0.921, -1.179,
    -3.268, 3.032, 0.933, -1.156, -3.23, 3.028, 0.953, -1.131, -3.209, 3.059, 0.976, -1.112, -3.182, 3.071, 0.99,
    -1.087, -3.155, 3.097, 1.014, -1.103, -3.133, 3.118, 1.035, -1.039, -3.116, 3.144, 1.061, -1.013, -3.101,
    3.178, 1.092, -0.993, -3.089, 3.217, 1.125, -0.972, -3.072, 3.265, 1.159, -0.949, -3.066, 3.321, 1.204, -0.921,
    -3.055, 3.381, 1.252, -0.898, -3.071
)  # fmt: skip
OS1_64_SHIFT = (
    19, 13, 6, 0, 19, 13, 6, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1,
    19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 19, 13, 7, 1, 20, 14, 7, 1
)  # fmt: skip
OS1_64_BEAM_ORIGIN_MM = 12.163
OS1_64_LIDAR_Z_MM = 36.18

# ouster-lidar/ouster-sdk tests/pcaps/OS-1-128_v2.3.0_1024x10.json (OS-1-128, firmware 2.3.0)
OS1_128_SOURCE = "ouster-lidar/ouster-sdk tests/pcaps/OS-1-128_v2.3.0_1024x10.json (OS-1-128, firmware 2.3.0)"
OS1_128_ALTITUDE = (
    20.95, 20.67, 20.36, 20.03, 19.73, 19.41, 19.11, 18.76, 18.47, 18.14, 17.82, 17.5, 17.19, 16.86, 16.53, 16.2,
    15.89, 15.56, 15.23, 14.9, 14.57, 14.23, 13.9, 13.57, 13.25, 12.91, 12.57, 12.22, 11.9, 11.55, 11.2, 10.87,
    10.54, 10.18, 9.84, 9.51, 9.15, 8.81, 8.47, 8.11, 7.78, 7.43, 7.08, 6.74, 6.39, 6.04, 5.7, 5.34, 4.98, 4.64,
    4.29, 3.93, 3.58, 3.24, 2.88, 2.53, 2.17, 1.82, 1.47, 1.12, 0.78, 0.41, 0.07, -0.28, -0.64, -0.99, -1.35, -1.7,
    -2.07, -2.4, -2.75, -3.11, -3.46, -3.81, -4.15, -4.5, -4.86, -5.22, -5.57, -5.9, -6.27, -6.61, -6.97, -7.3,
    -7.67, -8.01, -8.35, -8.69, -9.05, -9.38, -9.71, -10.07, -10.42, -10.76, -11.09, -11.43, -11.78, -12.12,
    -12.46, -12.78, -13.15, -13.46, -13.8, -14.12, -14.48, -14.79, -15.11, -15.46, -15.79, -16.12, -16.45, -16.76,
    -17.11, -17.44, -17.74, -18.06, -18.39, -18.72, -19.02, -19.32, -19.67, -19.99, -20.27, -20.57, -20.92, -21.22,
    -21.54, -21.82
)  # fmt: skip
OS1_128_AZIMUTH = (
    4.21, 1.41, -1.4, -4.22, 4.22, 1.41, -1.4, -4.23, 4.21, 1.4, -1.42, -4.2, 4.22, 1.41, -1.4, -4.23, 4.21, 1.41,
    -1.41, -4.21, 4.22, 1.4, -1.41, -4.2, 4.22, 1.42, -1.4, -4.2, 4.22, 1.41, -1.42, -4.21, 4.22, 1.41, -1.4,
    -4.21, 4.2, 1.4, -1.4, -4.22, 4.21, 1.41, -1.41, -4.21, 4.22, 1.41, -1.4, -4.21, 4.21, 1.41, -1.4, -4.21, 4.2,
    1.41, -1.4, -4.21, 4.2, 1.4, -1.41, -4.21, 4.22, 1.4, -1.4, -4.21, 4.22, 1.42, -1.4, -4.2, 4.2, 1.42, -1.4,
    -4.22, 4.22, 1.41, -1.4, -4.2, 4.23, 1.41, -1.4, -4.2, 4.21, 1.41, -1.4, -4.21, 4.21, 1.41, -1.4, -4.21, 4.22,
    1.41, -1.39, -4.21, 4.23, 1.41, -1.39, -4.22, 4.23, 1.4, -1.4, -4.2, 4.21, 1.41, -1.41, -4.2, 4.22, 1.42,
    -1.39, -4.22, 4.24, 1.41, -1.41, -4.22, 4.23, 1.41, -1.39, -4.21, 4.23, 1.41, -1.39, -4.2, 4.23, 1.4, -1.39,
    -4.2, 4.22, 1.42, -1.39, -4.2
)  # fmt: skip
OS1_128_SHIFT = (
    24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0,
    24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0,
    24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0,
    24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0, 24, 16, 8, 0
)  # fmt: skip
OS1_128_BEAM_ORIGIN_MM = 15.806
OS1_128_LIDAR_Z_MM = 36.18

# ouster-lidar/ouster-sdk tests/pcaps/OS-0-128-U1_v2.3.0_1024x10.json (OS-0-128, firmware 2.3.0)
OS0_128_SOURCE = "ouster-lidar/ouster-sdk tests/pcaps/OS-0-128-U1_v2.3.0_1024x10.json (OS-0-128, firmware 2.3.0)"
OS0_128_ALTITUDE = (
    45.75, 44.7, 43.93, 43.47, 42.72, 41.68, 40.94, 40.46, 39.7, 38.69, 37.95, 37.47, 36.71, 35.72, 35, 34.51,
    33.74, 32.78, 32.06, 31.56, 30.8, 29.85, 29.13, 28.62, 27.86, 26.93, 26.23, 25.7, 24.93, 24.03, 23.33, 22.79,
    22.03, 21.16, 20.46, 19.91, 19.13, 18.3, 17.6, 17.04, 16.27, 15.45, 14.76, 14.19, 13.41, 12.62, 11.94, 11.34,
    10.55, 9.81, 9.13, 8.51, 7.71, 6.99, 6.31, 5.68, 4.87, 4.17, 3.5, 2.86, 2.06, 1.37, 0.71, 0.04, -0.77, -1.43,
    -2.09, -2.77, -3.6, -4.23, -4.9, -5.6, -6.43, -7.05, -7.71, -8.43, -9.24, -9.85, -10.51, -11.28, -12.07,
    -12.65, -13.34, -14.1, -14.91, -15.48, -16.16, -16.95, -17.77, -18.32, -18.99, -19.8, -20.62, -21.17, -21.84,
    -22.68, -23.5, -24.02, -24.7, -25.56, -26.39, -26.9, -27.57, -28.46, -29.29, -29.78, -30.47, -31.36, -32.21,
    -32.68, -33.37, -34.29, -35.14, -35.6, -36.29, -37.24, -38.11, -38.55, -39.24, -40.21, -41.08, -41.51, -42.23,
    -43.22, -44.09, -44.52, -45.24, -46.26
)  # fmt: skip
OS0_128_AZIMUTH = (
    11.24, 3.93, -3.29, -10.34, 10.81, 3.75, -3.18, -10, 10.41, 3.61, -3.1, -9.7, 10.09, 3.49, -3.02, -9.45, 9.81,
    3.39, -2.96, -9.23, 9.56, 3.3, -2.91, -9.05, 9.35, 3.21, -2.87, -8.88, 9.15, 3.14, -2.83, -8.76, 8.99, 3.06,
    -2.8, -8.63, 8.85, 3.02, -2.79, -8.55, 8.73, 2.96, -2.77, -8.49, 8.64, 2.93, -2.77, -8.41, 8.55, 2.89, -2.76,
    -8.38, 8.5, 2.86, -2.77, -8.37, 8.45, 2.83, -2.77, -8.35, 8.41, 2.82, -2.77, -8.35, 8.39, 2.8, -2.8, -8.39,
    8.39, 2.79, -2.82, -8.43, 8.4, 2.8, -2.83, -8.47, 8.42, 2.79, -2.87, -8.55, 8.46, 2.79, -2.92, -8.63, 8.51,
    2.78, -2.96, -8.73, 8.58, 2.8, -3.01, -8.86, 8.66, 2.83, -3.07, -9.01, 8.78, 2.85, -3.14, -9.17, 8.9, 2.88,
    -3.22, -9.35, 9.05, 2.91, -3.31, -9.57, 9.23, 2.95, -3.41, -9.83, 9.44, 3.01, -3.51, -10.12, 9.7, 3.08, -3.64,
    -10.47, 9.99, 3.15, -3.8, -10.88, 10.34, 3.24, -3.98, -11.35
)  # fmt: skip
OS0_128_SHIFT = (
    64, 43, 23, 3, 63, 43, 23, 4, 62, 42, 23, 4, 61, 42, 23, 5, 60, 42, 24, 6, 59, 41, 24, 6, 59, 41, 24, 7, 58,
    41, 24, 7, 58, 41, 24, 7, 57, 41, 24, 8, 57, 40, 24, 8, 57, 40, 24, 8, 56, 40, 24, 8, 56, 40, 24, 8, 56, 40,
    24, 8, 56, 40, 24, 8, 56, 40, 24, 8, 56, 40, 24, 8, 56, 40, 24, 8, 56, 40, 24, 8, 56, 40, 24, 7, 56, 40, 24, 7,
    56, 40, 23, 7, 57, 40, 23, 6, 57, 40, 23, 6, 57, 40, 23, 5, 58, 40, 23, 5, 58, 40, 22, 4, 59, 41, 22, 3, 60,
    41, 22, 2, 60, 41, 21, 1, 61, 41, 21, 0
)  # fmt: skip
OS0_128_BEAM_ORIGIN_MM = 27.67
OS0_128_LIDAR_Z_MM = 36.18

# ouster-lidar/ouster-sdk tests/pcaps/OS-2-128-U1_v2.3.0_1024x10.json (OS-2-128, firmware 2.3.0)
OS2_128_SOURCE = "ouster-lidar/ouster-sdk tests/pcaps/OS-2-128-U1_v2.3.0_1024x10.json (OS-2-128, firmware 2.3.0)"
OS2_128_ALTITUDE = (
    10.76, 10.58, 10.42, 10.24, 10.1, 9.93, 9.76, 9.57, 9.41, 9.24, 9.09, 8.91, 8.75, 8.57, 8.41, 8.23, 8.08, 7.9,
    7.74, 7.55, 7.39, 7.21, 7.03, 6.86, 6.7, 6.53, 6.35, 6.18, 6.02, 5.83, 5.67, 5.5, 5.32, 5.14, 4.97, 4.81, 4.63,
    4.46, 4.28, 4.11, 3.95, 3.76, 3.58, 3.43, 3.24, 3.07, 2.9, 2.72, 2.55, 2.37, 2.21, 2.03, 1.87, 1.69, 1.51,
    1.32, 1.16, 0.98, 0.81, 0.63, 0.46, 0.29, 0.11, -0.05, -0.25, -0.42, -0.58, -0.76, -0.93, -1.11, -1.28, -1.45,
    -1.63, -1.81, -1.97, -2.16, -2.32, -2.5, -2.68, -2.85, -3.02, -3.19, -3.37, -3.55, -3.73, -3.9, -4.07, -4.25,
    -4.4, -4.58, -4.75, -4.94, -5.11, -5.28, -5.46, -5.64, -5.8, -5.96, -6.15, -6.32, -6.49, -6.66, -6.84, -7,
    -7.17, -7.35, -7.51, -7.69, -7.86, -8.04, -8.22, -8.38, -8.55, -8.72, -8.89, -9.06, -9.23, -9.4, -9.57, -9.74,
    -9.91, -10.07, -10.24, -10.41, -10.58, -10.75, -10.92, -11.09
)  # fmt: skip
OS2_128_AZIMUTH = (
    2.07, 0.66, -0.71, -2.08, 2.07, 0.69, -0.7, -2.09, 2.06, 0.67, -0.71, -2.06, 2.06, 0.69, -0.71, -2.07, 2.07,
    0.69, -0.71, -2.07, 2.07, 0.69, -0.7, -2.08, 2.05, 0.68, -0.69, -2.06, 2.06, 0.69, -0.69, -2.07, 2.08, 0.69,
    -0.69, -2.06, 2.08, 0.69, -0.69, -2.07, 2.08, 0.69, -0.69, -2.05, 2.08, 0.7, -0.68, -2.06, 2.09, 0.7, -0.67,
    -2.05, 2.08, 0.7, -0.68, -2.05, 2.08, 0.71, -0.67, -2.06, 2.08, 0.71, -0.68, -2.05, 2.07, 0.71, -0.67, -2.05,
    2.08, 0.7, -0.68, -2.05, 2.09, 0.71, -0.66, -2.05, 2.09, 0.71, -0.67, -2.05, 2.09, 0.71, -0.66, -2.05, 2.1,
    0.71, -0.66, -2.05, 2.09, 0.73, -0.67, -2.05, 2.1, 0.72, -0.66, -2.05, 2.09, 0.72, -0.66, -2.05, 2.11, 0.73,
    -0.69, -2.03, 2.1, 0.72, -0.65, -2.04, 2.11, 0.72, -0.67, -2.05, 2.1, 0.72, -0.66, -2.04, 2.11, 0.72, -0.66,
    -2.04, 2.1, 0.72, -0.65, -2.03, 2.11, 0.73, -0.66, -2.04
)  # fmt: skip
OS2_128_SHIFT = (
    12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8,
    4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0,
    12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8,
    4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0, 12, 8, 4, 0
)  # fmt: skip
OS2_128_BEAM_ORIGIN_MM = 13.762
OS2_128_LIDAR_Z_MM = 78.296


def velodyne_table(
    elevation: tuple[float, ...], azimuth_cw: tuple[float, ...] | None, time_us: tuple[float, ...] | None, source: str
) -> BeamTable:
    """A Velodyne / Hesai per-laser table (clockwise offsets, microseconds) in our conventions."""
    az = None if azimuth_cw is None else [-a for a in azimuth_cw]
    tt = None if time_us is None else [t * 1e-6 for t in time_us]
    return from_laser_order(list(elevation), az, tt, source=source)


def ouster_table(
    altitude: tuple[float, ...],
    azimuth: tuple[float, ...],
    shift: tuple[int, ...],
    beam_origin_mm: float,
    lidar_z_mm: float,
    source: str,
) -> BeamTable:
    """An Ouster metadata table in our conventions (azimuth negated, millimetres to metres)."""
    return BeamTable(
        tuple(float(a) for a in altitude),
        tuple(-float(a) for a in azimuth),
        pixel_shift=tuple(int(s) for s in shift),
        beam_origin_m=beam_origin_mm * 1e-3,
        lidar_z_m=lidar_z_mm * 1e-3,
        source=source,
    )


# whose driver conventions each preset follows (its point fields and ring numbering: io/point_layouts.py); kept
# apart from the tables so that sensor dictionaries, and the digests of stores and simulations, do not change
PRESET_VENDORS = {
    "hdl64e-beams": "velodyne",
    "vlp16-beams": "velodyne",
    "vlp32c-beams": "velodyne",
    "vls128-beams": "velodyne",
    "pandar40p-beams": "hesai",
    "os1-64-beams": "ouster",
    "os1-128-beams": "ouster",
    "os0-128-beams": "ouster",
    "os2-128-beams": "ouster",
}


def published_tables() -> dict[str, tuple[BeamTable, int, float, str]]:
    """name -> (table, columns, max range in metres, description) of every preset with beams."""
    return {
        "hdl64e-beams": (
            velodyne_table(HDL64E_ELEVATION, None, None, "Velodyne HDL-64E S2 manual, nominal two-block layout"),
            2080, 120.0, "Velodyne HDL-64E (KITTI), two-block beam table, 2080 columns",
        ),
        "vlp16-beams": (
            velodyne_table(VLP16_ELEVATION, None, VLP16_TIME_US, "Velodyne VLP-16 user manual"),
            1808, 100.0, "Velodyne VLP-16 beam table, 1808 columns (10 Hz)",
        ),
        "vlp32c-beams": (
            velodyne_table(VLP32C_ELEVATION, VLP32C_AZIMUTH, VLP32C_TIME_US, "Velodyne VLP-32C user manual"),
            1808, 200.0, "Velodyne VLP-32C beam table with azimuth offsets, 1808 columns (10 Hz)",
        ),
        "vls128-beams": (
            velodyne_table(VLS128_ELEVATION, VLS128_AZIMUTH, VLS128_TIME_US, VLS128_SOURCE),
            1872, 245.0, "Velodyne VLS-128 beam table with azimuth offsets, 1872 columns (10 Hz)",
        ),
        "pandar40p-beams": (
            velodyne_table(PANDAR40P_ELEVATION, PANDAR40P_AZIMUTH, PANDAR40P_TIME_US, "HesaiLidar_General_SDK"),
            1792, 200.0, "Hesai Pandar40P beam table with azimuth offsets, 1792 columns (10 Hz)",
        ),
        "os1-64-beams": (
            ouster_table(OS1_64_ALTITUDE, OS1_64_AZIMUTH, OS1_64_SHIFT, OS1_64_BEAM_ORIGIN_MM, OS1_64_LIDAR_Z_MM,
                         OS1_64_SOURCE),
            1024, 120.0, "Ouster OS1-64 (metadata of a real unit), staggered, 1024 columns",
        ),
        "os1-128-beams": (
            ouster_table(OS1_128_ALTITUDE, OS1_128_AZIMUTH, OS1_128_SHIFT, OS1_128_BEAM_ORIGIN_MM,
                         OS1_128_LIDAR_Z_MM, OS1_128_SOURCE),
            1024, 120.0, "Ouster OS1-128 (metadata of a real unit), staggered, 1024 columns",
        ),
        "os0-128-beams": (
            ouster_table(OS0_128_ALTITUDE, OS0_128_AZIMUTH, OS0_128_SHIFT, OS0_128_BEAM_ORIGIN_MM,
                         OS0_128_LIDAR_Z_MM, OS0_128_SOURCE),
            1024, 50.0, "Ouster OS0-128 (metadata of a real unit), staggered, 1024 columns",
        ),
        "os2-128-beams": (
            ouster_table(OS2_128_ALTITUDE, OS2_128_AZIMUTH, OS2_128_SHIFT, OS2_128_BEAM_ORIGIN_MM,
                         OS2_128_LIDAR_Z_MM, OS2_128_SOURCE),
            1024, 240.0, "Ouster OS2-128 (metadata of a real unit), staggered, 1024 columns",
        ),
    }  # fmt: skip
