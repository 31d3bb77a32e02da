"""What the command families share: parameter and trial loading, the progress bar, the
executor option, and the argument helpers.

Nothing here prints to stdout; warnings and progress go to stderr. Every refusal is an
:class:`~model.core.errors.IpwecError`, which :func:`model.cli.main.main` turns into
``error: ...`` and exit status 2.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

from ..core import configs
from ..core.errors import IpwecError

__all__ = ["load_params", "parse_map", "progress_printer", "read_trials", "executor_from_args",
           "add_scheduler_arg", "add_config_arg", "positive", "add_trial_format_args",
           "trial_format", "add_bound_arg", "parse_bounds"]


def load_params(config: str, path: str | None, bounds: dict | None = None):
    """The parameter set of ``config``: the paper's defaults, or the JSON file at ``path``,
    with ``bounds`` ({name: (lower, upper)}, :func:`parse_bounds`) replacing the paper's
    (and the file's) before the values are checked against them.

    Raises IpwecError if the file does not exist, ParameterError if it is not a valid set.
    """
    from ..core.params import ParamSet, check_bounds, default_params

    if path is None:
        base = default_params(config)
        return base.replace(bounds=check_bounds(config, bounds)) if bounds else base
    p = Path(path)
    if not p.exists():
        raise IpwecError(f"--params: file {p} does not exist")
    return ParamSet.from_json(p, config, bounds)


def add_bound_arg(p) -> None:
    """The repeatable --bound NAME=LO:HI option (widened or narrowed parameter bounds)."""
    p.add_argument("--bound", action="append", metavar="NAME=LO:HI",
                   help="a parameter's bounds instead of the paper's, SI units (theta_s in "
                   "rad), e.g. --bound m_2=0.5:30 (repeatable): values are checked against "
                   "them and identification searches within them; a bound beyond physical "
                   "sense (a mass <= 0, a friction < 0, LO >= HI) is refused")


def parse_bounds(items: list[str] | None) -> dict[str, tuple[float, float]]:
    """``--bound NAME=LO:HI`` options as {name: (lo, hi)}; IpwecError naming the option
    when one is not of that form (the model checks names and physical sense)."""
    out: dict[str, tuple[float, float]] = {}
    for item in items or []:
        name, _, rng = item.partition("=")
        parts = rng.split(":")
        try:
            if not name.strip() or len(parts) != 2:
                raise ValueError
            lo, hi = float(parts[0]), float(parts[1])
        except ValueError:
            raise IpwecError(f"--bound {item!r}: expected NAME=LO:HI with numbers, e.g. "
                             "m_2=0.5:30") from None
        out[name.strip()] = (lo, hi)
    return out


def add_trial_format_args(p) -> None:
    """The --sep, --decimal and --columns options of the commands that read trial files."""
    p.add_argument("--sep", choices=(",", ";", "tab"), metavar="{',',';',tab}",
                   help="CSV column separator (default: ',', or ';' / a tab when the header "
                   "has no comma and the rows line up)")
    p.add_argument("--decimal", choices=(".", ","), metavar="{'.',','}",
                   help="CSV decimal mark (default '.'; ',' is taken by itself for a ';' or "
                   "tab file whose numbers are all written 0,5)")
    p.add_argument("--columns", metavar="NAME,NAME,...",
                   help="the column names of a MATLAB file's N x k matrix, e.g. "
                   "t,tau_gen,theta_rel[deg] (default: a cell array of names in the file)")


def trial_format(args) -> dict:
    """The trial reader's sep, decimal and columns from the options of
    :func:`add_trial_format_args` (absent options: None)."""
    from ..data.formats import split_names

    cols = getattr(args, "columns", None)
    return {"sep": getattr(args, "sep", None), "decimal": getattr(args, "decimal", None),
            "columns": split_names(cols) if cols else None}


def parse_map(items: list[str] | None) -> dict:
    """``--map ROLE=COLUMN[unit]`` options as the trial reader's mapping {role: column}."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise IpwecError(f"--map {item!r}: expected ROLE=COLUMN or ROLE=COLUMN[unit]")
        role, col = item.split("=", 1)
        out[role.strip()] = col.strip()
    return out


#: a plain (non-terminal) progress log writes a line at every this much of the work
PLAIN_STEP = 0.1


def progress_printer(stream=None):
    """A ``progress(fraction, message)`` callback on ``stream`` (stderr): a tqdm bar with
    rate and ETA on a terminal; on anything else (a log file, CI) a plain line at every
    :data:`PLAIN_STEP` of the work and at the end, with the elapsed time and an ETA."""
    stream = stream or sys.stderr
    if getattr(stream, "isatty", lambda: False)():
        return _tqdm_progress(stream)
    state = {"last": -1.0, "t0": time.monotonic()}

    def show(frac, msg):
        if frac - state["last"] < PLAIN_STEP and frac < 1.0:
            return
        state["last"] = frac
        spent = time.monotonic() - state["t0"]
        eta = f", about {spent * (1 - frac) / frac:.0f} s left" if 0 < frac < 1 else ""
        print(f"  {100 * frac:5.1f} % after {spent:.0f} s{eta}: {msg}", file=stream,
              flush=True)
    return show


def _tqdm_progress(stream):
    from tqdm import tqdm

    bar = tqdm(total=1.0, file=stream, unit="job", leave=True, dynamic_ncols=True,
               bar_format="  {l_bar}{bar}| {elapsed}<{remaining} {postfix}")

    def show(frac, msg):
        bar.n = min(max(float(frac), 0.0), 1.0)
        bar.set_postfix_str(str(msg)[:60], refresh=False)
        bar.refresh()
        if frac >= 1.0:
            bar.close()
    return show


def read_trials(paths, config, fmt: dict | None = None) -> dict:
    """Trial files as {name: Trial}, the name the file's stem (primed when repeated);
    ``fmt``: the reader's sep, decimal and columns (:func:`trial_format`).

    Each trial's warnings are printed to stderr with its path; a bad file raises TrialError.
    """
    from ..data.trials import read_trial

    out = {}
    for p in paths or []:
        tr = read_trial(p, config=config, **(fmt or {}))
        for w in tr.warnings:
            print(f"warning: {p}: {w}", file=sys.stderr)
        name = Path(p).stem
        while name in out:
            name += "'"
        out[name] = tr
    return out


def executor_from_args(args, workers: int = 1):
    """The executor the --scheduler option (else $IPWEC_DASK_SCHEDULER) names, else
    ``workers`` local processes (--workers; this process for 1).

    Raises IpwecError for --workers above 1 with a scheduler set, ExecutorError if the
    scheduler cannot be reached."""
    from ..runtime.executor import ENV_SCHEDULER, make_executor

    scheduler = getattr(args, "scheduler", None)
    named = scheduler if scheduler is not None else os.environ.get(ENV_SCHEDULER, "")
    if workers != 1 and named.strip().lower() not in ("", "local"):
        where = "--scheduler" if scheduler is not None else f"${ENV_SCHEDULER}"
        raise IpwecError(f"--workers {workers} asks for local processes and {where} names "
                         f"the Dask cluster {named.strip()}, whose workers run the cases; "
                         "give one of them (--scheduler local: local processes)")
    ex = make_executor(scheduler, workers=workers)
    if ex.name == "dask":
        print(f"executor: {ex.describe()}", file=sys.stderr)
    return ex


def add_scheduler_arg(p) -> None:
    """The --scheduler option of the commands that can run on a Dask cluster."""
    p.add_argument("--scheduler", help="Dask scheduler to run the work on, tcp://host:8786 "
                   "(default: $IPWEC_DASK_SCHEDULER; unset or 'local': this machine)")


def add_config_arg(p, required: bool = True, help: str | None = "rig configuration") -> None:
    """The --config option: one of swing, pendulum, system."""
    p.add_argument("--config", required=required, choices=configs.CONFIGS, help=help)


def positive(value, option: str) -> float:
    """``value`` as a float if it is a finite number above zero, else IpwecError naming
    ``option``."""
    if value is None or not (math.isfinite(value) and value > 0):
        raise IpwecError(f"{option} must be a positive number, got {value!r}")
    return float(value)
