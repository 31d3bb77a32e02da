"""The dashboard's static files at ``/`` and plotly.js at ``/vendor/plotly.min.js``.

The files are the source tree's ``frontend/`` (a clone, an editable install), else the
copy a non-editable install puts under ``<prefix>/share/ipwec/frontend`` (pyproject's
data-files), else ``IPWEC_FRONTEND_DIR``; with none of them the API still serves and
``/`` says what is missing.
"""

from __future__ import annotations

import sysconfig
from pathlib import Path

from fastapi import FastAPI, HTTPException
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles

from .settings import Settings

__all__ = ["frontend_dirs", "find_frontend", "mount_frontend"]

SOURCE = Path(__file__).resolve().parent.parent / "frontend"


def frontend_dirs(settings: Settings) -> list[Path]:
    """Where the dashboard's files are looked for, in order."""
    given = [Path(settings.frontend_dir)] if settings.frontend_dir else []
    installed = [Path(sysconfig.get_path("data", scheme)) / "share" / "ipwec" / "frontend"
                 for scheme in (sysconfig.get_default_scheme(), "posix_user")
                 if scheme in sysconfig.get_scheme_names()]
    return [*given, SOURCE, *installed]


def find_frontend(settings: Settings) -> Path | None:
    """The first of :func:`frontend_dirs` with an ``index.html``, or None."""
    return next((d for d in frontend_dirs(settings) if (d / "index.html").is_file()), None)


def _plotly_js() -> Path | None:
    """plotly.min.js as the plotly package ships it, or None."""
    try:
        import plotly
    except ImportError:
        return None
    cand = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return cand if cand.exists() else None


def mount_frontend(app: FastAPI, settings: Settings) -> None:
    """The dashboard's static files at ``/`` and plotly.js at ``/vendor/plotly.min.js``."""
    plotly_js = _plotly_js()
    found = find_frontend(settings)
    app.state.frontend = found

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def _plotly():
        if plotly_js is None:
            raise HTTPException(404, "plotly.js is not installed with the plotly package")
        return FileResponse(plotly_js, media_type="application/javascript")

    if found is not None:
        app.mount("/", StaticFiles(directory=found, html=True), name="frontend")
        return
    missing = ("the dashboard's files are not installed (looked in "
               + ", ".join(str(d) for d in frontend_dirs(settings))
               + "); set IPWEC_FRONTEND_DIR to a copy of the repository's frontend/ folder. "
               "The API works without them: /docs")

    @app.get("/", include_in_schema=False)
    def _no_dashboard():
        return JSONResponse(status_code=404, content={"detail": missing})
