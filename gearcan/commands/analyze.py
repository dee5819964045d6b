"""`gearcan analyze`: not implemented yet."""

from __future__ import annotations

import argparse

from gearcan.errors import GearcanError

HELP = "(analyze: not implemented yet)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    pass


def main(args: argparse.Namespace) -> int:
    raise GearcanError("analyze is not implemented yet")
