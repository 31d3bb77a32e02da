"""How failures become answers: every one a JSON :class:`~server.schemas.ErrorBody`,
``{"detail": "...", "errors": [...]}``, its ``detail`` a sentence naming the field.

A model error (:class:`model.core.errors.IpwecError`: a bad parameter, grid, trial file,
effect) is a 422; an id the store does not hold is a 404; a request the schemas refuse is
a 422 whose ``detail`` names each field and what is wrong with it and whose ``errors`` keep
each one's ``loc`` (as FastAPI gives it: ``["body", "free", 0]``), ``type`` and ``msg``; a
body that is not JSON at all is a 400. A route's own refusal of a field (:class:`Refused`:
an unknown trial id, a parameter the configuration does not have) carries the same
``errors``.
"""

from __future__ import annotations

from collections.abc import Sequence

from fastapi import FastAPI, HTTPException, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from model.core.errors import IpwecError, TrialTooLarge

from .schemas import ErrorBody
from .store import NotFound

__all__ = ["add_error_handlers", "responses", "Refused", "where"]

#: what each error status means on this API (every one answers an :class:`ErrorBody`)
MEANING = {
    400: "the body cannot be decoded at all (not UTF-8 JSON, not multipart form data)",
    401: "the server has an API token and the request's is missing or wrong",
    404: "no record with that id (the detail names the field)",
    409: "the record or the server is in a state that does not allow it (a running job "
         "cannot be deleted, a finished one not cancelled; no 3D view): the detail says",
    413: "the upload or trajectory is larger than this server accepts",
    422: "a field is invalid; the detail names each one and the rule it breaks, errors "
         "lists them (loc, type, msg)",
    429: "the job queue is full; try again when some have run",
}


def responses(*codes: int) -> dict:
    """The OpenAPI ``responses`` of a route for these error statuses, plus 401 (every
    /api route answers it when the server has a token)."""
    return {c: {"model": ErrorBody, "description": MEANING[c]}
            for c in sorted({401, *codes})}


def where(loc: Sequence[str | int]) -> str:
    """A field's place as the detail names it: ``train_sets[1][0]``, ``signal.rate`` (the
    ``body``/``query``/``path`` part left out)."""
    out = ""
    for x in loc:
        if x in ("body", "query", "path", "header") and not out:
            continue
        out += f"[{x}]" if isinstance(x, int) else (f".{x}" if out else str(x))
    return out


class Refused(HTTPException):
    """A route's refusal of one field: ``status`` (422, or 404 for an id the store does not
    hold), ``loc`` as in a validation error (``("body", "free", 0)``), ``msg`` and a
    ``type``; answered as ``{"detail": "free[0]: msg", "errors": [{loc, type, msg}]}``."""

    def __init__(self, status: int, loc: Sequence[str | int], msg: str,
                 type: str = "value_error"):
        self.errors = [{"loc": list(loc), "type": type, "msg": msg}]
        super().__init__(status, f"{where(loc)}: {msg}" if where(loc) else msg)


def _type_of(exc: Exception) -> str:
    """``ParameterError`` -> ``parameter_error``."""
    name = type(exc).__name__
    return "".join(f"_{c.lower()}" if c.isupper() and i else c.lower()
                   for i, c in enumerate(name))


# Starlette types a handler as taking any Exception; each is registered for one class only
async def _model_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, IpwecError)
    status = 413 if isinstance(exc, TrialTooLarge) else 422
    name = getattr(exc, "name", None) or getattr(exc, "column", None)
    return JSONResponse(status_code=status, content={"detail": str(exc), "errors": [
        {"loc": [name] if isinstance(name, str) else [], "type": _type_of(exc),
         "msg": str(exc)}]})


async def _not_found(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, NotFound)
    return JSONResponse(status_code=404, content={"detail": f"no record with id {exc}"})


async def _http(request: Request, exc: Exception) -> JSONResponse:
    """FastAPI's answer to an HTTPException, with a :class:`Refused`'s ``errors``."""
    assert isinstance(exc, StarletteHTTPException)
    errors = getattr(exc, "errors", None)
    if errors is None:
        return await http_exception_handler(request, exc)  # type: ignore[return-value]
    return JSONResponse(status_code=exc.status_code, headers=exc.headers,
                        content={"detail": exc.detail, "errors": errors})


def _not_json(e: dict) -> bool:
    """A validation error that says the body is no JSON at all: it does not parse, or it
    came as bytes of another content type."""
    loc = tuple(e.get("loc", ()))
    return e.get("type") == "json_invalid" or (
        loc == ("body",) and isinstance(e.get("input"), (bytes, bytearray)))


async def _invalid(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errs = list(exc.errors())
    bad = next((e for e in errs if _not_json(e)), None)
    if bad is not None:
        why = (bad.get("ctx") or {}).get("error") or bad.get("msg")
        msg = (f"not valid JSON ({why})" if bad.get("type") == "json_invalid" else
               "not JSON; send it with Content-Type: application/json")
        return JSONResponse(status_code=400, content={"detail": f"body: {msg}", "errors": [
            {"loc": ["body"], "type": "json_invalid", "msg": msg}]})
    parts, items = [], []
    for e in errs:
        loc = [x if isinstance(x, (str, int)) else str(x) for x in e.get("loc", ())]
        got = e.get("input")
        shown = (f" (got {got!r})" if isinstance(got, (str, int, float, bool)) and
                 len(repr(got)) <= 60 and e.get("type") != "missing" else "")
        parts.append(f"{where(loc)}: {e.get('msg')}{shown}")
        items.append({"loc": loc, "type": str(e.get("type", "value_error")),
                      "msg": str(e.get("msg", ""))})
    return JSONResponse(status_code=422, content={"detail": "; ".join(parts),
                                                  "errors": items})


def add_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(IpwecError, _model_error)
    app.add_exception_handler(NotFound, _not_found)
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(RequestValidationError, _invalid)
