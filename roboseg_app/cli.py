"""The ``roboseg`` console script.

Each sub-command lives in ``roboseg_app/commands/<name>.py`` and exposes ``register(subparsers)``; the
registered handler receives the parsed arguments and returns an exit code. Errors RoboSeg raises on purpose
(bad input, unreachable poses, missing SDKs) print one clear line and exit 2; bugs keep their traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from roboseg.errors import RoboSegError

# Sub-command modules, in help order. A module that fails to import is a bug, not a missing feature.
COMMAND_MODULES: list[str] = ["robot"]

log = logging.getLogger("roboseg")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="roboseg", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-vv for debug)")
    parser.add_argument("--config", action="append", default=[], metavar="YAML",
                        help="config file(s) merged over the defaults, in order")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="override one config value, e.g. --set camera.depth_noise.enabled=false")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"roboseg_app.commands.{name}").register(sub)
    return parser


def setup_logging(verbosity: int) -> None:
    level = logging.WARNING if verbosity <= 0 else logging.INFO if verbosity == 1 else logging.DEBUG
    if verbosity == 0:
        level = logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    try:
        return int(args.handler(args) or 0)
    except RoboSegError as exc:
        print(f"roboseg: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("roboseg: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
