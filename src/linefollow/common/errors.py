"""The one base class of every error a user can cause (bad file, name or option)."""


class LinefollowError(ValueError):
    """Reported by the command line as one line, without a traceback."""


def not_a_file(path, what: str = "file") -> str:
    """Why ``path``, which is not a regular file, cannot be read as a ``what``: it is missing,
    a folder, or a device, pipe or socket (each said as what it is)."""
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        return f"{p}: a folder, not a {what}"
    if p.exists():
        return f"{p}: a device, pipe or socket, not a {what}"
    return f"{p}: no such {what}"
