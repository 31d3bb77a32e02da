"""Trials: upload a CSV, Parquet or MATLAB file, list a page at a time, read (decimated, a time
window), delete.

An upload's ``sep`` (``,`` ``;`` or ``tab``) and ``decimal`` (``.`` or ``,``) say how a CSV
is written (default: ``,`` and ``.``, or ``;``/tab with decimal commas when the file is
unambiguous); ``columns`` names the columns of a MATLAB file's N x k matrix when the file
does not (comma-separated, e.g. ``t,tau_gen,theta_rel[deg]``). MATLAB files may be v5/v7
or v7.3 (HDF5), with one vector per column, a struct of them, or a matrix with names
(:mod:`model.data.formats`)."""

from __future__ import annotations

import json
import logging
import time

import numpy as np
from typing import Annotated, Literal, NamedTuple

from fastapi import (APIRouter, File, Form, HTTPException, Path, Query, Request, Response,
                     UploadFile)
from fastapi.responses import JSONResponse
from fastapi.concurrency import run_in_threadpool

from model.core.configs import check_config

from .. import bridge
from ..deps import SettingsDep, StoreDep
from ..errors import responses
from ..schemas import Config, TrialData, TrialPage, TrialPublic
from ..settings import Settings

router = APIRouter(prefix="/api/trials", tags=["trials"])
log = logging.getLogger(__name__)


def _checked_size(data: bytes, settings: Settings) -> None:
    """413 for a file over the byte limit (``data`` is read one byte past it); the row
    limit is the reader's (a CSV's rows counted as parsed, a binary file's before it is
    decoded), a 413 as well."""
    if len(data) > settings.max_upload_bytes:
        raise HTTPException(413, f"file: larger than the {settings.max_upload_bytes} "
                                 f"bytes this server accepts")


def _mapping(text: str | None) -> dict[str, str] | None:
    """The form's ``mapping`` field (JSON role -> column) or None; 422 naming it if bad."""
    try:
        mp = json.loads(text) if text else None
    except json.JSONDecodeError:
        raise HTTPException(422, "mapping: not valid JSON (expected {\"role\": "
                                 "\"column[unit]\"})") from None
    if mp is not None and not (isinstance(mp, dict) and all(
            isinstance(k, str) and isinstance(v, str) for k, v in mp.items())):
        raise HTTPException(422, "mapping: expected an object of role -> column")
    return mp


TrialId = Annotated[str, Path(min_length=1, max_length=64)]
_SPLIT = ("rows with empty (NaN) cells: refused naming them (false), or the trial split "
          "there into parts of at least 100 rows, each stored with a warning (true)")
#: a CSV's column separator, its decimal mark
Sep = Literal[",", ";", "tab", "\t"]
Decimal = Literal[".", ","]
_SEP = ("a CSV's column separator (default ',', or ';' / a tab when the header has no comma "
        "and the rows line up)")
_DECIMAL = ("a CSV's decimal mark (default '.'; ',' is taken by itself for a ';' or tab file "
            "whose numbers are all written 0,5); ',' needs a separator other than ','")
_COLUMNS = ("the column names of a MATLAB file's N x k matrix, comma-separated, e.g. "
            "t,tau_gen,theta_rel[deg] (default: a cell array of names in the file)")


@router.post("", status_code=201, response_model=TrialPublic, responses=responses(413, 422),
             summary="Upload a trial file (CSV, Parquet or MATLAB .mat)")
async def upload(settings: SettingsDep, store: StoreDep, file: UploadFile = File(...),
                 config: Config = Form(...),
                 name: str | None = Form(None, max_length=200),
                 mapping: str | None = Form(None, max_length=10_000,
                                            description="JSON role -> column[unit]"),
                 split_gaps: bool = Form(False, description=_SPLIT),
                 sep: Sep | None = Form(None, description=_SEP),
                 decimal: Decimal | None = Form(None, description=_DECIMAL),
                 columns: str | None = Form(None, max_length=10_000, description=_COLUMNS)):
    """The file's columns are mapped to the configuration's channels by name (or
    ``mapping``), converted to SI units and checked (docs/trials.md); every refusal names
    the column or row."""
    data = await file.read(settings.max_upload_bytes + 1)
    return await _stored(data, settings, store, config, name or file.filename or "trial",
                         mapping, split_gaps, _Format(sep, decimal, columns))


_RAW_BODY = {"requestBody": {"required": True, "description": "the file's bytes, as is",
                             "content": {"application/octet-stream": {
                                 "schema": {"type": "string", "format": "binary"}},
                                 "text/csv": {"schema": {"type": "string"}}}}}


@router.post("/raw", status_code=201, response_model=TrialPublic,
             responses=responses(400, 413, 422), openapi_extra=_RAW_BODY,
             summary="Upload a trial file as the request body (the fast path)")
async def upload_raw(request: Request, settings: SettingsDep, store: StoreDep,
                     config: Config, name: str | None = Query(None, max_length=200),
                     mapping: str | None = Query(None, max_length=10_000,
                                                 description="JSON role -> column[unit]"),
                     split_gaps: bool = Query(False, description=_SPLIT),
                     sep: Sep | None = Query(None, description=_SEP),
                     decimal: Decimal | None = Query(None, description=_DECIMAL),
                     columns: str | None = Query(None, max_length=10_000,
                                                 description=_COLUMNS)):
    """The same as the form upload, the file being the body itself (``Content-Type``
    ``text/csv`` or ``application/octet-stream``; CSV, Parquet or MATLAB, known by its
    bytes): no multipart parsing, which took most of the time of a 100 MB upload."""
    t0, chunks, size = time.perf_counter(), [], 0
    async for chunk in request.stream():
        chunks.append(chunk)
        size += len(chunk)
        if size > settings.max_upload_bytes:
            break
    data = b"".join(chunks)  # one copy, and bytes from here on (the reader copies none)
    del chunks
    if not data:
        raise HTTPException(422, "body: empty; send the trial file's bytes as the body")
    log.debug("upload: %d bytes received in %.3f s", len(data), time.perf_counter() - t0)
    return await _stored(data, settings, store, config, name or "trial", mapping,
                         split_gaps, _Format(sep, decimal, columns))


class _Format(NamedTuple):
    """How an upload is written: a CSV's separator and decimal mark, a MATLAB matrix's
    column names (comma-separated); None: found from the file."""
    sep: str | None = None
    decimal: str | None = None
    columns: str | None = None


async def _stored(data: bytes, settings: Settings, store, config: str, name: str,
                  mapping: str | None, split_gaps: bool = False,
                  fmt: _Format = _Format()) -> dict:
    """Check, parse and store one uploaded file (CPU work off the event loop); split at
    its empty cells into parts when asked, the first part's record answered with every
    part's id in ``parts``."""
    check_config(config)
    _checked_size(data, settings)
    mp = _mapping(mapping)
    t0 = time.perf_counter()
    trials = await run_in_threadpool(bridge.read_trial, data, config, mp, split_gaps,
                                     settings.max_rows, sep=fmt.sep, decimal=fmt.decimal,
                                     columns=fmt.columns or None, filename=name)
    t1 = time.perf_counter()
    label = name.strip()[:120] or "trial"
    recs = [await run_in_threadpool(store.add_trial, tr,
                                    label if len(trials) == 1 else f"{label} ({k + 1})")
            for k, tr in enumerate(trials)]
    log.info("trial %s stored: %d rows, %d bytes, read and checked in %.3f s, stored in "
             "%.3f s", recs[0]["id"], sum(r["n"] for r in recs), len(data), t1 - t0,
             time.perf_counter() - t1)
    return {**recs[0], "parts": [r["id"] for r in recs]} if split_gaps else recs[0]


@router.get("", response_model=TrialPage, responses=responses(422),
            summary="List trials, oldest first, a page at a time")
def trials(store: StoreDep, config: Config | None = None,
           limit: int | None = Query(None, ge=1, le=1000),
           offset: int = Query(0, ge=0, le=10**9)):
    items, total = store.trials(config, limit=limit, offset=offset)
    return {"items": items, "total": total, "limit": limit, "offset": offset}


@router.get("/{tid}", response_model=TrialPublic, responses=responses(404),
            summary="A trial's record")
def trial(tid: TrialId, store: StoreDep):
    return store.trial(tid)


ARROW = "application/vnd.apache.arrow.stream"
_JSON_DATA = {"schema": {"$ref": "#/components/schemas/TrialData"}}
_DATA = {200: {"content": {"application/json": _JSON_DATA,
                           ARROW: {"schema": {"type": "string", "format": "binary"}}},
               "description": "the samples: JSON, or an Arrow IPC stream (format=arrow or "
                              f"Accept: {ARROW}) with a column t and one per role"}}


@router.get("/{tid}/data", response_model=TrialData, responses=_DATA | responses(404, 422),
            summary="A trial's samples (a window, decimated), as JSON or Arrow")
def trial_data(request: Request, tid: TrialId, store: StoreDep,
               decimate: int = Query(1, ge=1, le=100_000),
               t0: float | None = Query(None, ge=-1e9, le=1e9),
               t1: float | None = Query(None, ge=-1e9, le=1e9),
               max_points: int = Query(200_000, ge=10, le=2_000_000),
               format: Literal["json", "arrow"] | None = Query(
                   None, description="the answer's format (default: the Accept header's, "
                                     "else JSON)")):
    """The trial's samples between ``t0`` and ``t1`` (s), every ``decimate``-th, at most
    ``max_points`` of them (decimated further if needed). Arrow (IPC stream, float64
    columns, SI units; the schema's metadata has ``decimate``) is the fast path for long
    trials: no number is written as text."""
    tr = store.load_trial(tid)
    sel = np.ones(tr.n, bool)
    if t0 is not None:
        sel &= tr.t >= t0
    if t1 is not None:
        sel &= tr.t <= t1
    idx = np.flatnonzero(sel)
    every = max(decimate, int(np.ceil(idx.size / max_points)))
    idx = idx[::every]
    if format == "arrow" or (format is None and ARROW in request.headers.get("accept", "")):
        return Response(bridge.arrow_stream({"t": tr.t[idx], **{k: v[idx] for k, v in
                                                               tr.columns.items()}},
                                            {"id": tid, "decimate": str(every)}),
                        media_type=ARROW)
    # plain json.dumps: FastAPI's encoder walks every float
    return JSONResponse({"id": tid, "decimate": every, "t": tr.t[idx].tolist(),
                         "columns": {k: v[idx].tolist() for k, v in tr.columns.items()}})


@router.delete("/{tid}", status_code=204, responses=responses(404),
               summary="Delete a trial")
def delete_trial(tid: TrialId, store: StoreDep):
    store.delete_trial(tid)
    return Response(status_code=204)
