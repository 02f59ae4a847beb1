"""The one exception type of the bag package."""


class BagError(RuntimeError):
    """A bag cannot be written or read; the message names the file, topic or value at fault."""
