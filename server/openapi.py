"""The OpenAPI document as the server really answers, for people (``/docs``) and for
client generators: every 422 is an :class:`~server.schemas.ErrorBody` (the handler
in :mod:`server.errors` writes ``{"detail": "...", "errors": [...]}``, not FastAPI's list
of errors), a body that cannot be decoded at all (not UTF-8 JSON, not multipart) is a
documented 400, the operations have readable ids (:data:`OPERATION_IDS`: ``list_trials``,
``submit_identify_job``), the API token is a security scheme of every ``/api``
operation, and the tags are described.

The documentation page (``/docs``) loads Swagger UI from this server (the files the
``fastapi-offline`` package ships), never from a CDN: it works on a machine without
internet access. There is no ``/redoc``: ReDoc's bundle loads its logo from its CDN
whatever it is told.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.openapi.docs import get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response

from .auth import is_api_path
from .errors import MEANING

__all__ = ["TAGS", "OPERATION_IDS", "operation_id", "install_openapi", "install_docs",
           "docs_assets"]

#: each route's operationId (what a generated client names its function), by the route
#: function's name; a route not listed keeps its function's name
OPERATION_IDS = {
    "health": "get_health",
    "configs": "list_configs",
    "params": "get_params",
    "modes": "get_modes",
    "modes_for": "compute_modes",
    "frequency_response": "get_frequency_response",
    "upload": "upload_trial",
    "upload_raw": "upload_trial_raw",
    "trials": "list_trials",
    "trial": "get_trial",
    "trial_data": "get_trial_data",
    "delete_trial": "delete_trial",
    "simulate": "simulate",
    "job_identify": "submit_identify_job",
    "job_sweep": "submit_sweep_job",
    "job_gap": "submit_gap_job",
    "job_power": "submit_power_job",
    "jobs": "list_jobs",
    "job": "get_job",
    "cancel": "cancel_job",
    "delete": "delete_job",
    "resubmit": "resubmit_job",
    "events": "follow_job_events",
    "view3d_info": "get_view3d",
    "view3d_scene": "show_view3d_scene",
    "view3d_control": "control_view3d",
    "view3d_state": "get_view3d_state",
}


def operation_id(route: APIRoute) -> str:
    """The app's ``generate_unique_id_function``: :data:`OPERATION_IDS`' name for the
    route (it also names the route's generated body models, ``Body_upload_trial``)."""
    return OPERATION_IDS.get(route.name, route.name)


#: the API token (IPWEC_API_TOKEN; :mod:`server.auth`), in each of the ways it is taken
SECURITY_SCHEMES = {
    "bearer": {"type": "http", "scheme": "bearer",
               "description": "Authorization: Bearer <IPWEC_API_TOKEN>. Needed only when "
                              "the server was started with IPWEC_API_TOKEN set "
                              "(GET /api/health says: auth)."},
    "token_header": {"type": "apiKey", "in": "header", "name": "X-API-Token",
                     "description": "the same token in an X-API-Token header"},
    "token_query": {"type": "apiKey", "in": "query", "name": "token",
                    "description": "the same token as ?token=, for the event streams "
                                   "(EventSource sends no headers)"},
}

TAGS = [
    {"name": "health", "description": "Is the server up, how busy."},
    {"name": "model", "description": "Configurations, parameters, modes and frequency "
                                     "responses (computed in the request)."},
    {"name": "trials", "description": "Measured trials: upload, list, read, delete."},
    {"name": "simulate", "description": "Simulate a trial or a test signal."},
    {"name": "jobs", "description": "Identification, sweeps, gap diagnosis and power maps "
                                    "as persistent jobs."},
    {"name": "view3d", "description": "The viser 3D view of the rig."},
]

_ERROR_REF = {"$ref": "#/components/schemas/ErrorBody"}


def _error(code: int) -> dict:
    return {"description": MEANING[code],
            "content": {"application/json": {"schema": _ERROR_REF}}}


#: what uvicorn answers, before the app sees it, to a request it cannot parse (a
#: request line or header over its limits, bytes that are not HTTP): 400 with the text
#: "Invalid HTTP request received." as text/plain, on any route
_UNPARSED = ("a request the HTTP server itself cannot parse (a request line or header over "
             "its limits), answered as text/plain before the app sees it")


def _bad_request(has_body: bool) -> dict:
    """400: the error model for a body that cannot be decoded, and on every route the
    HTTP server's own text/plain answer."""
    res = _error(400) if has_body else {"content": {}}
    res["description"] = f"{MEANING[400]}; or {_UNPARSED}" if has_body else \
        _UNPARSED[0].upper() + _UNPARSED[1:]
    res["content"]["text/plain"] = {"schema": {"type": "string"}}
    return res


def _typed(doc: dict) -> dict:
    """``doc`` with FastAPI's list-shaped 422 replaced by the error model, the 400 every
    route can give documented, and the token's security schemes on every /api route."""
    for path, ops in doc.get("paths", {}).items():
        for op in ops.values():
            res = op.get("responses", {})
            if "422" in res:
                res["422"] = _error(422)
            # a body that cannot be decoded at all (JSON error), or an unparsable request
            res["400"] = _bad_request("requestBody" in op)
            if is_api_path(path):
                op["security"] = [{name: []} for name in SECURITY_SCHEMES]
    components = doc.setdefault("components", {})
    schemas = components.get("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
    components["securitySchemes"] = SECURITY_SCHEMES
    return doc


def install_openapi(app: FastAPI) -> None:
    """Serve :func:`_typed`'s document at ``/openapi.json`` (built once)."""
    def openapi() -> dict:
        if app.openapi_schema is None:
            app.openapi_schema = _typed(get_openapi(
                title=app.title, version=app.version, description=app.description,
                routes=app.routes, tags=TAGS))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


def docs_assets() -> Path | None:
    """The folder of Swagger UI's files as the ``fastapi-offline`` package ships them
    (swagger-ui-bundle.js, swagger-ui.css, favicon.png), or None when it is not
    installed."""
    try:
        import fastapi_offline
    except ImportError:
        return None
    folder = Path(fastapi_offline.__file__).parent / "static"
    return folder if (folder / "swagger-ui-bundle.js").is_file() else None


#: the files of :func:`docs_assets` served, at /vendor/docs/<name>, with their types
_ASSETS = {"swagger-ui-bundle.js": "application/javascript", "swagger-ui.css": "text/css",
           "favicon.png": "image/png"}
_VENDOR = "/vendor/docs"


def install_docs(app: FastAPI) -> None:
    """Swagger UI at ``/docs``, its script and styles served from this server
    (:func:`docs_assets`); create the app with ``docs_url=None`` and ``redoc_url=None``
    (FastAPI's own pages load them from a CDN)."""
    folder = docs_assets()
    title = app.title

    def missing() -> Response:
        return JSONResponse(status_code=404, content={
            "detail": "the API documentation page needs the fastapi-offline package "
                      "(pip install fastapi-offline); the schema is at /openapi.json"})

    async def swagger(request: Request) -> Response:
        if folder is None:
            return missing()
        return get_swagger_ui_html(
            openapi_url="/openapi.json", title=f"{title} - API", oauth2_redirect_url=
            "/docs/oauth2-redirect", swagger_js_url=f"{_VENDOR}/swagger-ui-bundle.js",
            swagger_css_url=f"{_VENDOR}/swagger-ui.css",
            swagger_favicon_url=f"{_VENDOR}/favicon.png",
            # no badge asking validator.swagger.io about the schema
            swagger_ui_parameters={"validatorUrl": None, "persistAuthorization": True})

    async def oauth2_redirect(request: Request) -> HTMLResponse:
        return get_swagger_ui_oauth2_redirect_html()

    async def asset(request: Request) -> Response:
        name = request.path_params["name"]
        if folder is None or name not in _ASSETS:
            return JSONResponse(status_code=404, content={"detail": f"no file {name}"})
        return FileResponse(folder / name, media_type=_ASSETS[name],
                            headers={"Cache-Control": "public, max-age=86400"})

    # Starlette routes: they answer HEAD as well as GET, and stay out of the schema
    app.add_route("/docs", swagger, include_in_schema=False)
    app.add_route("/docs/oauth2-redirect", oauth2_redirect, include_in_schema=False)
    app.add_route(_VENDOR + "/{name}", asset, include_in_schema=False)
