"""Third-party libraries that need care on import: pysocialforce (its logging), imported once, here."""

from __future__ import annotations

import logging
import os
import tempfile
from types import ModuleType

_PYSOCIALFORCE: ModuleType | None = None


def pysocialforce() -> ModuleType:
    """The ``pysocialforce`` module, imported without its side effects.

    On import, pysocialforce 1.1.2 sets the root logger to DEBUG, adds a stream handler to it, and opens
    ``./file.log`` in the working directory (utils/logging.py); here the import runs in a temporary
    directory with messages up to INFO muted, and the root logger's level and handlers are put back.
    """
    global _PYSOCIALFORCE
    if _PYSOCIALFORCE is None:
        root = logging.getLogger()
        level, handlers, disabled = root.level, list(root.handlers), logging.root.manager.disable
        cwd = os.getcwd()
        with tempfile.TemporaryDirectory() as scratch:
            os.chdir(scratch)
            logging.disable(logging.INFO)  # (what matplotlib logs on import, at DEBUG, while the root is at DEBUG)
            try:
                import pysocialforce as psf
            finally:
                os.chdir(cwd)
                for handler in list(root.handlers):
                    if handler not in handlers:
                        root.removeHandler(handler)
                        handler.close()
                root.setLevel(level)
                logging.disable(disabled)
        _PYSOCIALFORCE = psf
    return _PYSOCIALFORCE
