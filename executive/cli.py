"""The ``executive`` command line: sub-commands are the modules of ``executive.commands``."""
from __future__ import annotations

import argparse
import importlib
import sys

from executive.commands import COMMAND_MODULES
from executive.errors import UserError
from hardware.errors import HardwareError, SceneError
from motion.errors import PlanningError
from perception.errors import PerceptionError

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """Reports a bad argument in one line (the usage block is one --help away), exit 2."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="executive",
        description="Target-oriented grasp executive: a py-trees grasp cycle for a simulated or real Kinova Jaco2.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"executive.commands.{name}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args._run(args) or 0)
    except (UserError, SceneError, HardwareError, PerceptionError, PlanningError, FileNotFoundError) as exc:
        print(f"executive {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"executive {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`): not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
