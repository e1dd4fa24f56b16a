"""Frame and unit conventions used throughout maplite (thesis 6.5.1; ARCHITECTURE.md "Data flow").

- Frames follow ROS REP-103: x forward, y left, z up. The vehicle origin is the centre of the
  rear axle (thesis 6.5.1). World frames are UTM (easting = x, northing = y, metres).
- Units are SI: metres, radians, seconds. Yaw is measured counter-clockwise from the UTM
  x (east) axis.
- Quaternions are stored in (qx, qy, qz, qw) order, as in the GROUNDED CSV files (thesis 6.4.2).
"""

QUATERNION_ORDER = ("qx", "qy", "qz", "qw")

#: LGPR array geometry (thesis 5.4.1): 11 channels across a 1.52 m array, mounted 32 cm above ground.
LGPR_NUM_CHANNELS = 11
LGPR_NUM_DEPTH_BINS = 369
LGPR_ARRAY_WIDTH_M = 1.52
LGPR_ARRAY_LENGTH_M = 0.61
LGPR_MOUNT_HEIGHT_M = 0.32
LGPR_RATE_HZ = 126.0
#: RTK-GPS ground truth rate (thesis 5.6.3).
GPS_RATE_HZ = 100.0
