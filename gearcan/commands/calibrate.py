"""`gearcan calibrate`: not implemented yet."""

from __future__ import annotations

import argparse

from gearcan.errors import GearcanError

HELP = "(calibrate: not implemented yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> int:
    raise GearcanError("calibrate is not implemented yet")
