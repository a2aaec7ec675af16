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
COMMAND_MODULES: list[str] = ["robot", "sim", "grasp", "discover", "resolve", "run", "trials", "tree", "calib", "map",
                              "eval"]

log = logging.getLogger("roboseg")


def _add_global_options(parser: argparse.ArgumentParser, default) -> None:
    parser.add_argument("-v", "--verbose", action="count", default=0 if default is None else default,
                        help="debug logging")
    parser.add_argument("--config", action="append", default=[] if default is None else default, metavar="YAML",
                        help="config file(s) merged over the defaults, in order")
    parser.add_argument("--set", action="append", default=[] if default is None else default, metavar="KEY=VALUE",
                        dest="overrides", help="override one config value, e.g. --set camera.depth_noise.enabled=false")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="roboseg", description=__doc__.splitlines()[0])
    _add_global_options(parser, None)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"roboseg_app.commands.{name}").register(sub)
    return parser


def setup_logging(verbosity: int) -> None:
    level = logging.DEBUG if verbosity >= 1 else logging.INFO
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s", datefmt="%H:%M:%S")
    # third-party chatter that says nothing about the run
    for noisy in ("OpenGL", "OpenGL.acceleratesupport", "matplotlib", "PIL", "urllib3", "filelock"):
        logging.getLogger(noisy).setLevel(max(level, logging.WARNING))


def _split_global_options(argv: list[str]) -> tuple[argparse.Namespace, list[str]]:
    """Global options may come anywhere on the line (``roboseg sim scan ... --set a.b=1``): take them out first."""
    pre = argparse.ArgumentParser(add_help=False)
    _add_global_options(pre, None)
    return pre.parse_known_args(argv)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    globals_, rest = _split_global_options(argv)
    args = parser.parse_args(rest)
    args.verbose, args.config, args.overrides = globals_.verbose, globals_.config, globals_.overrides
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
