"""What the command line shows of the library's log records (the library only logs; the CLI decides)."""

from __future__ import annotations

import logging
import os
import sys

LOG_LEVEL_ENV = "GPRTWIN_LOG"  # e.g. GPRTWIN_LOG=INFO (or DEBUG) for the library's progress records


def configure_logging(default: str = "WARNING") -> int:
    """Send log records at or above $GPRTWIN_LOG (else `default`) to stderr, once; returns the level used."""
    name = os.environ.get(LOG_LEVEL_ENV, default).strip().upper()
    level = logging.getLevelName(name)
    if not isinstance(level, int):
        print(f"warning: {LOG_LEVEL_ENV}={name!r} is not a logging level; using {default}", file=sys.stderr)
        level = logging.getLevelName(default)
    root = logging.getLogger()
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
    root.setLevel(level)
    return level
