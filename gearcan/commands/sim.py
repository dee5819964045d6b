"""`gearcan sim`: not implemented yet."""

from __future__ import annotations

import argparse

from gearcan.errors import GearcanError

HELP = "(sim: not implemented yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> int:
    raise GearcanError("sim is not implemented yet")
