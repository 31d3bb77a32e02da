"""The viser 3D view: where it is, show a trajectory in it, play, pause or seek it,
and read where it is in time."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request

from ..deps import View3DDep, running_view
from ..errors import responses
from . import view3d_page
from ..schemas import ControlRequest, ControlState, SceneRequest, SceneShown, View3DInfo

router = APIRouter(prefix="/api/view3d", tags=["view3d"])

MAX_SAMPLES = 200_000


@router.get("", response_model=View3DInfo, responses=responses(),
            summary="Whether the 3D view runs, and where")
def view3d_info(request: Request, view: View3DDep):
    if view is None:
        return {"enabled": False, "url": None, "port": None,
                "detail": getattr(request.app.state, "view3d_error", "the 3D view is off")}
    # the page through this server's own port (one port to publish, tunnel or proxy), and
    # viser's own address beside it
    return {"enabled": True, "url": view3d_page.PATH, "direct_url": view.url, "port": view.port,
            "frames_drawn": view.frames_drawn}


@router.post("/scene", response_model=SceneShown, responses=responses(409, 413, 422),
             summary="Show a trajectory in the 3D view")
def view3d_scene(req: SceneRequest, view: View3DDep):
    """Show ``simulated`` (and ``measured`` as a ghost) over ``t`` (s); angles in rad."""
    v = running_view(view)
    if len(req.t) > MAX_SAMPLES:
        raise HTTPException(413, f"t: more than {MAX_SAMPLES} samples; decimate the "
                                 "trajectory")
    try:
        n = v.show(req.config, req.t, req.simulated or {}, req.measured, req.params,
                   req.title or "", inputs=req.inputs, floor=req.floor)
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from None
    return {"ok": True, "frames": n}


@router.post("/control", response_model=ControlState, responses=responses(409, 422),
             summary="Play, pause, seek or set the speed of the 3D view")
def view3d_control(req: ControlRequest, view: View3DDep):
    return running_view(view).control(req.action, req.time, req.speed)


@router.get("/state", response_model=ControlState, responses=responses(409),
            summary="Where the 3D view is in time (the page's plots follow it)")
def view3d_state(view: View3DDep):
    return running_view(view).state()
