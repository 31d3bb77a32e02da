"""How failures become answers: every one a JSON ``{"detail": "..."}`` naming the field.

A model error (:class:`model.core.errors.IpwecError`: a bad parameter, grid, trial file,
effect) is a 422; an id the store does not hold is a 404; a request the schemas refuse is
a 422 listing each field and what is wrong with it.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from model.core.errors import IpwecError

from .store import NotFound

__all__ = ["add_error_handlers"]


async def _model_error(request: Request, exc: IpwecError) -> JSONResponse:
    return JSONResponse(status_code=422, content={"detail": str(exc)})


async def _not_found(request: Request, exc: NotFound) -> JSONResponse:
    return JSONResponse(status_code=404, content={"detail": f"no record with id {exc}"})


async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
    parts = []
    for e in exc.errors():
        loc = ".".join(str(x) for x in e.get("loc", ()) if x != "body")
        parts.append(f"{loc}: {e.get('msg')}")
    return JSONResponse(status_code=422, content={"detail": "; ".join(parts)})


def add_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(IpwecError, _model_error)
    app.add_exception_handler(NotFound, _not_found)
    app.add_exception_handler(RequestValidationError, _invalid)
