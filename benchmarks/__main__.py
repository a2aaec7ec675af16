"""Run every benchmark module in this folder (``python -m benchmarks``) or the ones named on the command line."""

from __future__ import annotations

import importlib
import pkgutil
import sys
from pathlib import Path

SKIP = {"common", "__main__"}


def main(argv: list[str]) -> int:
    names = argv or sorted(m.name for m in pkgutil.iter_modules([str(Path(__file__).parent)]) if m.name not in SKIP)
    failed = []
    for name in names:
        print(f"=== benchmark {name} ===", flush=True)
        mod = importlib.import_module(f"benchmarks.{name}")
        try:
            mod.main()
        except Exception as exc:  # keep going: one broken benchmark must not hide the others' numbers
            print(f"benchmark {name} failed: {exc!r}", file=sys.stderr)
            failed.append(name)
    if failed:
        print(f"failed benchmarks: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
