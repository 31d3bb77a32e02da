"""One router per resource, each under its own prefix; :func:`server.app.create_app`
includes them in this order (the API's paths take precedence over the page's files)."""

from fastapi import FastAPI
from fastapi.responses import JSONResponse
from fastapi.routing import APIRoute

from . import health, jobs, params, simulate, trials, view3d

__all__ = ["ROUTERS", "add_method_guards"]

ROUTERS = (health.router, params.router, trials.router, simulate.router, jobs.router,
           view3d.router)

_METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "TRACE")


def add_method_guards(app: FastAPI) -> None:
    """405 with the path's real ``Allow`` for a method no API route of that path serves
    (else the dashboard's static mount at ``/`` would answer it, allowing GET and HEAD)."""
    allowed: dict[str, set[str]] = {}
    for route in (r for router in ROUTERS for r in router.routes):
        if isinstance(route, APIRoute):
            assert route.methods is not None  # an APIRoute has its methods (GET by default)
            # HEAD wherever GET (server.head.HeadAsGet): a GET path allows it
            allowed.setdefault(route.path, set()).update(
                route.methods | ({"HEAD"} if "GET" in route.methods else set()))
    # literal paths first: /api/trials/raw before /api/trials/{tid}, which would match it
    for path, methods in sorted(allowed.items(), key=lambda kv: "{" in kv[0]):
        allow = ", ".join(m for m in _METHODS if m in methods)

        app.add_api_route(path, _not_allowed(allow), include_in_schema=False,
                          methods=[m for m in _METHODS if m not in methods])


def _not_allowed(allow: str):
    async def not_allowed():
        return JSONResponse(status_code=405, content={"detail": "Method Not Allowed"},
                            headers={"Allow": allow})

    return not_allowed


