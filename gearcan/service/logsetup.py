"""Logging for the daemon: stderr only; plain lines when not on a TTY (journald adds time stamps), syslog level
prefixes ``<N>`` when running under journald (``JOURNAL_STREAM`` set)."""

from __future__ import annotations

import logging
import os
import sys

_PRIORITY = {logging.DEBUG: 7, logging.INFO: 6, logging.WARNING: 4, logging.ERROR: 3, logging.CRITICAL: 2}


class _JournalFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        return f"<{_PRIORITY.get(record.levelno, 6)}>{super().format(record)}"


def setup_logging(level: str = "info", stream=None) -> logging.Handler:
    """Configure the ``gearcan`` logger tree; returns the handler (replaced on each call)."""
    stream = stream or sys.stderr
    handler = logging.StreamHandler(stream)
    tty = hasattr(stream, "isatty") and stream.isatty()
    if tty:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
    elif os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(_JournalFormatter("%(name)s: %(message)s"))
    else:
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("gearcan")
    for h in list(root.handlers):
        if getattr(h, "_gearcan", False):
            root.removeHandler(h)
    handler._gearcan = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(getattr(logging, level.upper()))
    root.propagate = False
    return handler


def set_level(level: str) -> None:
    logging.getLogger("gearcan").setLevel(getattr(logging, level.upper()))
