"""The ``cellctl`` command line.

Exit codes: 0 done, 1 refused in this state, 2 usage or config error, 3 daemon unreachable.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

__all__ = ["main", "build_parser"]

EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_UNREACHABLE = 0, 1, 2, 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # usage errors exit 2, as argparse does, with our prefix
        self.print_usage(sys.stderr)
        self.exit(EXIT_USAGE, f"cellctl: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="cellctl", description="Controller of the vision-guided drilling cell.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    cfg = sub.add_parser("config", help="configuration tools")
    cfg_sub = cfg.add_subparsers(dest="config_command", required=True, parser_class=_Parser)
    check = cfg_sub.add_parser("check", help="validate a cell config file; exit 0 when valid, 2 when not")
    check.add_argument("file")
    check.set_defaults(func=_config_check)
    return parser


def _config_check(args: argparse.Namespace) -> int:
    from cellctl.config import ConfigError, load_cell_config

    try:
        cell = load_cell_config(args.file)
    except ConfigError as exc:
        for issue in exc.issues:
            print(issue, file=sys.stderr)
        n = len(exc.issues)
        print(f"{args.file}: {n} error{'s' if n != 1 else ''}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{args.file}: valid (robot {cell.robot.spec.name} at {cell.robot.host}, {cell.robot.rate_hz:g} Hz)")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
