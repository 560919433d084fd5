"""The ``jaxplan`` command line: one subcommand per job, each a module of ``experiments/``.

Every subcommand module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and has a module
docstring whose first line is its one-line help. The CLI is thin (STYLE.md habit 11): parse, build
params/model on the host, one jitted call, save results with their provenance.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# name -> module implementing it. Keep in the order `jaxplan --help` should list them.
COMMANDS: dict[str, str] = {
    "check": "experiments.check",
    "bench-core": "experiments.bench_core",
}


def _first_line(doc: str | None) -> str:
    return (doc or "").strip().splitlines()[0] if doc else ""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxplan",
        description=(
            "Real-time multi-objective trajectory re-planning for the ABB IRB 120 among moving "
            "obstacles (Kalman prediction, segment-sphere envelope, quintic plans, R2SMMOPSO), "
            "batched in JAX. Each subcommand below has its own --help."
        ),
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        module = importlib.import_module(module_name)
        doc = module.__doc__ or ""
        p = sub.add_parser(
            name,
            help=_first_line(doc),
            description=doc.strip(),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    from jaxplan import _env  # noqa: PLC0415

    _env.configure_xla_flags()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args._run(args) or 0)
    except ValueError as err:  # bad input: say what was wrong, no traceback
        print(f"jaxplan {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
