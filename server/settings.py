"""Server settings: command-line options, else ``IPWEC_*`` environment variables."""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path

__all__ = ["Settings", "default_data_dir"]


def default_data_dir() -> Path:
    """Per-user data dir: $XDG_DATA_HOME/ipwec, else ~/.local/share/ipwec."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "ipwec"


@dataclass
class Settings:
    data_dir: str = ""
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int = 2  # job worker processes at once
    max_upload_bytes: int = 100_000_000
    max_rows: int = 5_000_000
    max_grid_points: int = 2_500
    max_queue: int = 16  # queued jobs before 429
    sync_samples: int = 200_000  # simulate synchronously up to this many samples
    load_samples: bool = True  # load the bundled sample trials on first start
    view3d: bool = True  # run the viser 3D view
    view3d_port: int = 8080  # viser takes the next free port if this one is busy
    dask_scheduler: str = ""  # tcp://host:8786: run the jobs' tasks on this Dask cluster
    api_token: str = ""  # when set, every /api call needs it (Authorization: Bearer ...)

    def __post_init__(self):
        if not self.data_dir:
            self.data_dir = str(default_data_dir())

    @classmethod
    def from_env(cls, **overrides) -> "Settings":
        """IPWEC_DATA_DIR, IPWEC_HOST, IPWEC_PORT, IPWEC_WORKERS, IPWEC_MAX_UPLOAD_BYTES,
        IPWEC_MAX_ROWS, IPWEC_MAX_GRID_POINTS, IPWEC_MAX_QUEUE, IPWEC_SYNC_SAMPLES,
        IPWEC_LOAD_SAMPLES, IPWEC_VIEW3D, IPWEC_VIEW3D_PORT, IPWEC_DASK_SCHEDULER,
        IPWEC_API_TOKEN; explicit ``overrides`` (not None) win."""
        vals = {}
        for f in fields(cls):
            env = os.environ.get(f"IPWEC_{f.name.upper()}")
            if env is not None:
                if f.type in ("int", int):
                    vals[f.name] = int(env)
                elif f.type in ("bool", bool):
                    vals[f.name] = env.strip().lower() in ("1", "true", "yes", "on")
                else:
                    vals[f.name] = env
        vals.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**vals)

    @classmethod
    def env_names(cls) -> list[str]:
        """Every environment variable the server reads."""
        return [f"IPWEC_{f.name.upper()}" for f in fields(cls)]
