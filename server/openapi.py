"""The OpenAPI document as the server really answers: every 422 is an
:class:`~server.schemas.ErrorBody` (the handler in :mod:`server.errors` writes
``{"detail": "..."}``, not FastAPI's list of errors), a body that cannot be decoded at
all (not UTF-8, not multipart) is a documented 400, and the tags are described."""

from __future__ import annotations

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from .errors import MEANING

__all__ = ["TAGS", "install_openapi"]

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
    """``doc`` with FastAPI's list-shaped 422 replaced by the error model, and the 400
    every route can give documented."""
    for ops in doc.get("paths", {}).values():
        for op in ops.values():
            res = op.get("responses", {})
            if "422" in res:
                res["422"] = _error(422)
            # a body that cannot be decoded at all (JSON error), or an unparsable request
            res["400"] = _bad_request("requestBody" in op)
    schemas = doc.get("components", {}).get("schemas", {})
    for name in ("HTTPValidationError", "ValidationError"):
        schemas.pop(name, None)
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
