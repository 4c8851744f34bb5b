"""The one base class of every error a user can cause (bad file, name or option)."""


class LinefollowError(ValueError):
    """Reported by the command line as one line, without a traceback."""
