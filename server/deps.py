"""What a route needs from the running app, as ``Depends`` aliases for its signature.

The app factory puts the settings and the store on ``app.state`` and the lifespan adds the
job runner and the 3D view; a route names what it uses (``store: StoreDep``) and never
reaches for ``app.state`` itself. Tests build an app on a temporary data dir with
:func:`server.app.create_app` and these resolve to its objects.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request

from .jobs import JobRunner
from .settings import Settings
from .store import Store
from .view3d import View3D  # light: viser is imported when a view starts

__all__ = ["SettingsDep", "StoreDep", "RunnerDep", "View3DDep", "running_view",
           "get_settings", "get_store", "get_runner", "get_view3d"]


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_store(request: Request) -> Store:
    return request.app.state.store


def get_runner(request: Request) -> JobRunner | None:
    """The job runner, or None on an app made with ``start_jobs=False``."""
    return getattr(request.app.state, "runner", None)


def get_view3d(request: Request) -> View3D | None:
    """The viser 3D view, or None when it is off or did not start."""
    return getattr(request.app.state, "view3d", None)


def running_view(view: View3D | None) -> View3D:
    """``view`` itself; 409 when the 3D view is not running on this server."""
    if view is None:
        raise HTTPException(409, "the 3D view is not running on this server")
    return view


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
RunnerDep = Annotated[JobRunner | None, Depends(get_runner)]
View3DDep = Annotated[View3D | None, Depends(get_view3d)]
