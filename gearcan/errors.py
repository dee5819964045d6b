"""The error hierarchy: every error gearcan raises on purpose is a GearcanError."""

from __future__ import annotations


class GearcanError(Exception):
    """Base of all gearcan errors; the CLI prints ``error: <message>`` and exits non-zero."""

    exit_code = 1


class ConfigError(GearcanError):
    """A configuration or parameter file is invalid. The message names the key path, the value and what was
    expected, e.g. ``config.yaml: bus.bitrate: 'fast' is not an integer``."""

    exit_code = 2

    def __init__(self, path: str, message: str, source: str | None = None) -> None:
        self.key_path = path
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__(f"{prefix}{path}: {message}" if path else f"{prefix}{message}")


class InputError(GearcanError):
    """An input file (log, DBC) cannot be read at all."""


class BusError(GearcanError):
    """A CAN bus cannot be opened or has failed beyond recovery."""
