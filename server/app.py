"""The REST API (FastAPI). Create it with :func:`create_app`; ``ipwec serve`` runs it.

Every answer to a bad request is a 4xx with ``{"detail": "..."}`` naming the field, row
or column (and ``errors``, each with its ``loc``, ``type`` and ``msg``); nothing a user
sends reaches a 500 (:mod:`server.errors`). Every GET route answers HEAD too. The OpenAPI
document (:mod:`server.openapi`) is typed for client generators, and its page (``/docs``)
is served with no file from off the machine. The routes live in
:mod:`server.routes`, one router per resource; what they need comes through
:mod:`server.deps`. Long work runs as jobs (:mod:`server.jobs`).
"""

from __future__ import annotations

from contextlib import asynccontextmanager

from fastapi import FastAPI

from . import bridge
from .auth import TokenGuard
from .errors import add_error_handlers
from .head import HeadAsGet
from .jobs import JobRunner
from .openapi import install_docs, install_openapi, operation_id
from .routes import ROUTERS, add_method_guards, view3d_page
from .static import mount_frontend
from .settings import Settings
from .store import Store

__all__ = ["create_app"]


def create_app(settings: Settings | None = None, *, start_jobs: bool = True) -> FastAPI:
    """The app on ``settings`` (default: from the environment); ``start_jobs=False``
    leaves queued jobs queued (no runner), for tests of the API alone."""
    settings = settings or Settings.from_env()
    app = FastAPI(title="ipwec", version=bridge.version(), lifespan=_lifespan(start_jobs),
                  description="Models, identification and gap diagnosis of the "
                  "inverted-pendulum wave energy converter bench.",
                  generate_unique_id_function=operation_id,
                  docs_url=None, redoc_url=None)  # install_docs: served locally
    app.state.settings = settings
    app.state.store = Store(settings.data_dir)
    if settings.api_token:
        app.add_middleware(TokenGuard, token=settings.api_token)
    app.add_middleware(HeadAsGet)  # outermost: HEAD is a GET without its body
    add_error_handlers(app)
    for router in ROUTERS:
        app.include_router(router)
    add_method_guards(app)
    app.include_router(view3d_page.router)  # the 3D view through this port
    install_docs(app)
    mount_frontend(app, settings)  # last: the API's routes take precedence over the page's files
    install_openapi(app)
    return app


def _lifespan(start_jobs: bool):
    """Start-up: recover interrupted jobs, sample trials, the job runner, the 3D view;
    shut-down: stop the runner (terminating its workers) and the view."""

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        settings, store = app.state.settings, app.state.store
        app.state.recovered = store.recover()
        if settings.load_samples:
            from .samples import load_samples_async
            app.state.samples_thread = load_samples_async(store)
        runner = (JobRunner(store, workers=settings.workers,
                            scheduler=settings.dask_scheduler) if start_jobs else None)
        if runner is not None:
            runner.start()
        app.state.runner = runner
        app.state.view3d = _start_view3d(app, settings)
        yield
        if runner is not None:
            runner.stop()
        if app.state.view3d is not None:
            app.state.view3d.stop()

    return lifespan


def _start_view3d(app: FastAPI, settings: Settings):
    """The viser view, or None (off, or it failed: the API works without it)."""
    if not settings.view3d:
        return None
    try:
        from .view3d import View3D
        return View3D(settings.host, settings.view3d_port)
    except Exception as exc:  # the API works without the 3D view
        app.state.view3d_error = f"3D view not started: {exc}"
        return None
