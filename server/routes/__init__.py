"""One router per resource, each under its own prefix; :func:`server.app.create_app`
includes them in this order (the API's paths take precedence over the page's files)."""

from . import health, jobs, params, simulate, trials, view3d

__all__ = ["ROUTERS"]

ROUTERS = (health.router, params.router, trials.router, simulate.router, jobs.router,
           view3d.router)
