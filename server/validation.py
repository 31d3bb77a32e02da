"""Checks a job request passes before it is queued, so a bad one fails now with a 4xx
naming the field instead of later as a failed job."""

from __future__ import annotations

from fastapi import HTTPException

from . import bridge
from .settings import Settings
from .store import NotFound, Store

__all__ = ["check_queue", "check_trials", "check_grid", "grid_size"]


def check_queue(store: Store, settings: Settings) -> None:
    """429 when ``settings.max_queue`` jobs are already queued."""
    if store.count_jobs(("queued",)) >= settings.max_queue:
        raise HTTPException(429, f"the job queue is full ({settings.max_queue} queued); "
                                 "try again when some have run")


def check_trials(store: Store, config: str, ids, field: str) -> None:
    """404 for an id the store does not hold, 422 for a trial of another configuration."""
    for i in ids:
        try:
            rec = store.trial(i)
        except NotFound:
            raise HTTPException(404, f"{field}: no trial with id {i}") from None
        if rec["config"] != config:
            raise HTTPException(422, f"{field}: trial {i} is a {rec['config']} trial, "
                                     f"not {config}")


def grid_size(spec) -> int:
    """Points of a grid spec (a list, or {lo, hi, n}); 0 when ``n`` is not a number."""
    if isinstance(spec, dict):
        try:
            return int(spec.get("n", 0))
        except (TypeError, ValueError):
            return 0
    return len(spec)


def check_grid(req, rows: str, cols: str, settings: Settings) -> None:
    """A grid job's size (at most ``settings.max_grid_points``), grids and parameters."""
    a, b = (g.model_dump() if hasattr(g, "model_dump") else g
            for g in (getattr(req, rows), getattr(req, cols)))
    n_rows, n_cols = grid_size(a), grid_size(b)
    if n_rows * n_cols > settings.max_grid_points:
        raise HTTPException(422, f"{rows} x {cols}: {n_rows} x {n_cols} points, more "
                                 f"than the {settings.max_grid_points} allowed")
    bridge.grid(a, rows)
    bridge.grid(b, cols)
    bridge.make_params(req.config, req.params, bounds=req.bounds)
