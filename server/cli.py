"""The ``ipwec`` entry point: the model's commands plus ``serve``.

``model`` never imports ``server``; this module extends the model's parser instead.
"""

from __future__ import annotations

import argparse
import sys

from model.cli.main import build_parser as model_parser
from model.cli.main import configure_logging
from model.cli.main import main as model_main

__all__ = ["main", "build_parser", "version"]


def _cmd_serve(args) -> int:
    import uvicorn

    from .app import create_app
    from .settings import Settings

    settings = Settings.from_env(host=args.host, port=args.port, data_dir=args.data_dir,
                                 workers=args.workers, dask_scheduler=args.scheduler)
    app = create_app(settings)
    print(f"ipwec: serving http://{settings.host}:{settings.port}/ (API docs at /docs), "
          f"data in {settings.data_dir}, jobs on "
          f"{settings.dask_scheduler or 'local worker processes'}"
          f"{', API token required' if settings.api_token else ''}",
          file=sys.stderr, flush=True)
    # an open /api/jobs/{id}/events stream ends only with its job: without a graceful
    # timeout a stop (SIGTERM, Ctrl-C) would wait for the job to finish
    configure_logging(args.log_level)  # the subcommand's option, when given there
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=args.log_level,
                access_log=args.log_level == "debug", timeout_graceful_shutdown=5)
    return 0


def version() -> str:
    """The installed distribution's version (the model package's in a bare source tree)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("ipwec")
    except PackageNotFoundError:
        from model import __version__
        return __version__


def build_parser():
    ap = model_parser()
    ap.add_argument("--version", action="version", version=f"ipwec {version()}",
                    help="print the version and exit")
    sub = next(a for a in ap._actions if a.dest == "command")
    s = sub.add_parser("serve", help="run the dashboard, the REST API and the 3D view",
                       description="Serve the browser dashboard at http://HOST:PORT/, the "
                       "REST API under /api (OpenAPI at /docs) and the viser 3D view on its "
                       "own port (IPWEC_VIEW3D_PORT, default 8080, or the next free one).")
    s.add_argument("--host", help="bind address (default 127.0.0.1, or IPWEC_HOST)")
    s.add_argument("--port", type=int, help="port (default 8000, or IPWEC_PORT)")
    s.add_argument("--data-dir", help="where trials, jobs and results live (default: "
                   "IPWEC_DATA_DIR, else ~/.local/share/ipwec)")
    s.add_argument("--workers", type=int, help="job worker processes at once (default 2)")
    s.add_argument("--scheduler", help="run the jobs' tasks on this Dask scheduler, "
                   "tcp://host:8786 (default: IPWEC_DASK_SCHEDULER; unset: local processes)")
    s.add_argument("--log-level", default=argparse.SUPPRESS,
                   choices=("debug", "info", "warning", "error"),
                   help="the server's and uvicorn's log level (default warning; info adds "
                   "a line per job, debug every request)")
    s.set_defaults(func=_cmd_serve)
    return ap


def main(argv: list[str] | None = None) -> int:
    return model_main(argv, parser=build_parser())


if __name__ == "__main__":
    sys.exit(main())
