"""The one base class of every error a user can cause (bad file, name or option)."""


class LinefollowError(ValueError):
    """Reported by the command line as one line, without a traceback."""


def _kind(path) -> str | None:
    """What ``path`` is, in words: "a folder", "a file", "a device, pipe or socket", or None
    when nothing is there."""
    from pathlib import Path

    p = Path(path)
    if p.is_dir():
        return "a folder"
    if p.is_file():
        return "a file"
    return "a device, pipe or socket" if p.exists() else None


def not_a(path, what: str = "file") -> str:
    """Why ``path`` cannot be read as a ``what`` (a "Q-table file", a "run folder"): it is
    missing, or something else, said as what it is ("a folder, not a Q-table file")."""
    kind = _kind(path)
    return f"{path}: {kind}, not a {what}" if kind else f"{path}: no such {what}"
