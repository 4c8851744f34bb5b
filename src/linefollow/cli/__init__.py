"""The command line, an edge: ``linefollow COMMAND`` (nothing below it imports it)."""


def main(argv: list[str] | None = None) -> int:
    """``linefollow``'s entry point (``linefollow.cli.app.main``)."""
    from linefollow.cli.app import main as run

    return run(argv)
