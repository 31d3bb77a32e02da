"""The ``ipwec`` command line: simulate, modes, signal, bench, identify, reproduce, demo, gap,
gap-benchmark, sweep, bode, power.

Every command reads and writes ipwec's files (trial CSV, parameter JSON); a bad input ends
with ``error: ...`` naming the problem and exit status 2, never a traceback. The commands
live in one module per family (:mod:`.simulate`, :mod:`.identify`, :mod:`.gap`,
:mod:`.sweep`, :mod:`.power`), their shared helpers in :mod:`.common`; this module only
assembles the parser and runs a command.
"""

from __future__ import annotations

import argparse
import logging
import sys

from ..core.errors import IpwecError
from ..identification import residuals
from ..identification.residuals import JACOBIANS, check_jacobian, set_default_jacobian
from .gap import add_gap_commands
from .identify import add_identify_commands
from .power import add_power_commands
from .simulate import add_demo_command, add_simulate_commands
from .sweep import add_sweep_commands

__all__ = ["main", "build_parser", "configure_logging"]


def configure_logging(level: str) -> None:
    """The ``ipwec`` loggers (``model.*``, ``server.*``) at ``level`` on stderr."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    for name in ("model", "server"):
        logger = logging.getLogger(name)
        logger.setLevel(level.upper())
        if not logger.handlers:
            logger.addHandler(handler)


def build_parser() -> argparse.ArgumentParser:
    """The ``ipwec`` parser with every model command (in the order of the help listing)."""
    ap = argparse.ArgumentParser(prog="ipwec", description=(
        "Models of the inverted-pendulum wave energy converter bench (docs/model.md). "
        "Units are SI unless a column says otherwise."))
    ap.add_argument("--log-level", default="warning",
                    choices=("debug", "info", "warning", "error"),
                    help="what the ipwec loggers write to stderr (default warning)")
    ap.add_argument("--jacobian", choices=JACOBIANS, default=None,
                    help="how identifications and the gap diagnosis differentiate the "
                         "residuals: 'sensitivity' (forward sensitivities of the integrator), "
                         "'fd' (finite differences, for checking) or 'auto' (the cheaper of "
                         "the two for each problem); before the command, e.g. ipwec "
                         "--jacobian fd gap ... (default: $IPWEC_JACOBIAN, else auto)")
    sub = ap.add_subparsers(dest="command", required=True)
    add_simulate_commands(sub)
    add_identify_commands(sub)
    add_demo_command(sub)
    add_gap_commands(sub)
    add_sweep_commands(sub)
    add_power_commands(sub)
    return ap


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Run the command line; ``parser`` lets another package add commands (``serve``).

    Returns the exit status: 0, or 2 after printing ``error: ...`` for an IpwecError or an
    OSError (argparse itself exits with 2 on a bad option).
    """
    ap = parser or build_parser()
    args = ap.parse_args(argv)
    configure_logging(args.log_level)
    try:
        if args.jacobian is not None:
            set_default_jacobian(args.jacobian)  # worker processes inherit it
        check_jacobian(residuals.DEFAULT_JACOBIAN)  # a bad IPWEC_JACOBIAN, before any work
        return args.func(args)
    except (IpwecError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
