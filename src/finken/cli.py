"""The ``finken`` command.

Each sub-command lives next to the code it drives and registers itself here with a
``register(subparsers)`` function that sets ``func`` on its parser. A ``FinkenError``
anywhere becomes a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .errors import FinkenError


def build_parser() -> argparse.ArgumentParser:
    from . import commands

    parser = argparse.ArgumentParser(prog="finken", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for register in commands.REGISTRY:
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except FinkenError as error:
        print(f"finken: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("finken: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
