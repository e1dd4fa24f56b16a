"""The one error type of the map readers: names the file, the element/field and the expected form."""

from src.utils.errors import MapliteError



class MapFormatError(MapliteError, ValueError):
    """A map file or map object that cannot be used, with the reason and where it is."""
