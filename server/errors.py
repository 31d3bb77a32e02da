"""How failures become answers: every one a JSON ``{"detail": "..."}`` naming the field.

A model error (:class:`model.core.errors.IpwecError`: a bad parameter, grid, trial file,
effect) is a 422; an id the store does not hold is a 404; a request the schemas refuse is
a 422 listing each field and what is wrong with it.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from model.core.errors import IpwecError, TrialTooLarge

from .schemas import ErrorBody
from .store import NotFound

__all__ = ["add_error_handlers", "responses"]

#: what each error status means on this API (every one answers an :class:`ErrorBody`)
MEANING = {
    400: "the body cannot be decoded at all (not UTF-8 JSON, not multipart form data)",
    401: "the server has an API token and the request's is missing or wrong",
    404: "no record with that id (the detail names the field)",
    409: "the record or the server is in a state that does not allow it (a running job "
         "cannot be deleted, a finished one not cancelled; no 3D view): the detail says",
    413: "the upload or trajectory is larger than this server accepts",
    422: "a field is invalid; the detail names each one and the rule it breaks",
    429: "the job queue is full; try again when some have run",
}


def responses(*codes: int) -> dict:
    """The OpenAPI ``responses`` of a route for these error statuses, plus 401 (every
    /api route answers it when the server has a token)."""
    return {c: {"model": ErrorBody, "description": MEANING[c]}
            for c in sorted({401, *codes})}


# Starlette types a handler as taking any Exception; each is registered for one class only
async def _model_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, IpwecError)
    status = 413 if isinstance(exc, TrialTooLarge) else 422
    return JSONResponse(status_code=status, content={"detail": str(exc)})


async def _not_found(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, NotFound)
    return JSONResponse(status_code=404, content={"detail": f"no record with id {exc}"})


async def _invalid(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    parts = []
    for e in exc.errors():
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body")
        got = e.get("input")
        shown = (f" (got {got!r})" if isinstance(got, (str, int, float, bool)) and
                 len(repr(got)) <= 60 and e.get("type") != "missing" else "")
        parts.append(f"{loc}: {e.get('msg')}{shown}")
    return JSONResponse(status_code=422, content={"detail": "; ".join(parts)})


def add_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(IpwecError, _model_error)
    app.add_exception_handler(NotFound, _not_found)
    app.add_exception_handler(RequestValidationError, _invalid)
