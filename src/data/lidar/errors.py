"""The error raised for malformed lidar files (ARCHITECTURE.md "Errors and safety"): it names the file and the expected form."""


class LidarFormatError(ValueError):
    """A lidar scan or label file that cannot be read as documented."""
