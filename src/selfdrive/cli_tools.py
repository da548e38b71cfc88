"""``selfdrive calibrate`` and ``selfdrive bench`` (click commands only)."""

from __future__ import annotations

import sys

import click


def _not_yet(name: str, issue: str) -> None:
    click.echo(f"Error: 'selfdrive {name}' is not available yet ({issue}).", err=True)
    sys.exit(1)


@click.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def calibrate() -> None:
    """Find LAB colour thresholds for the line (not available yet)."""
    _not_yet("calibrate", "the calibration issue")


@click.command(context_settings={"ignore_unknown_options": True, "allow_extra_args": True})
def bench() -> None:
    """Measure perception, detector and run-loop speed on this machine (not available yet)."""
    _not_yet("bench", "the benchmarks issue")
