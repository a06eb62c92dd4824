"""Shared by the benchmark scripts: how a table cell prints a value."""

from __future__ import annotations


def fmt(v, nd: int = 2) -> str:
    """A table cell: '-' for None, yes/no for a bool, ``nd`` decimals for a float, else str()."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def progress(items, description: str, total: int | None = None):
    """``items``, with a progress bar on stderr (done of total, time left) when stderr is a terminal."""
    import sys

    from rich.console import Console
    from rich.progress import track

    console = Console(stderr=True)
    return track(items, description=description, total=total, console=console, disable=not sys.stderr.isatty(),
                 transient=True)
