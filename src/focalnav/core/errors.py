"""Exception types. Every error a user can cause is a :class:`FocalnavError`, so the CLI can
print it as one line and exit non-zero instead of showing a traceback."""


class FocalnavError(Exception):
    """Base class of every error caused by bad input, configuration or files."""


class InputError(FocalnavError, ValueError):
    """An array, image or file has the wrong shape, dtype, values or format."""


class ConfigError(FocalnavError, ValueError):
    """A configuration key is unknown or a value is out of range; the message names the field."""
