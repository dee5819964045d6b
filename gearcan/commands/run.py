"""`gearcan run`: not implemented yet."""

from __future__ import annotations

import argparse

from gearcan.errors import GearcanError

HELP = "(run: not implemented yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> int:
    raise GearcanError("run is not implemented yet")
