"""Server settings: command-line options, else ``IPWEC_*`` environment variables
(pydantic-settings). A bad value is refused when the server starts, naming the variable
and the rule it breaks."""

from __future__ import annotations

import os
from contextvars import ContextVar
from pathlib import Path
from typing import Annotated

from pydantic import Field, ValidationError, field_validator
from pydantic_core import ErrorDetails
from pydantic_settings import BaseSettings, SettingsConfigDict

from model.core.errors import ConfigError

__all__ = ["Settings", "SettingsError", "default_data_dir"]

Port = Annotated[int, Field(ge=1, le=65535)]
#: set while :meth:`Settings.from_env` builds its settings
_FROM_ENV: ContextVar[bool] = ContextVar("ipwec_settings_from_env", default=False)


def default_data_dir() -> Path:
    """Per-user data dir: $XDG_DATA_HOME/ipwec, else ~/.local/share/ipwec."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "ipwec"


class SettingsError(ConfigError):
    """An ``IPWEC_*`` variable (or option) the server cannot run with."""


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="IPWEC_", extra="forbid",
                                      validate_default=True)

    data_dir: str = ""
    host: str = Field("127.0.0.1", min_length=1)
    port: Port = 8000
    workers: int = Field(2, ge=1, le=256, description="job worker processes at once")
    max_upload_bytes: int = Field(100_000_000, ge=1)
    max_rows: int = Field(5_000_000, ge=1)
    max_grid_points: int = Field(2_500, ge=1)
    max_queue: int = Field(16, ge=1, description="queued jobs before 429")
    sync_samples: int = Field(200_000, ge=1, description="simulated synchronously up to "
                              "this many samples")
    load_samples: bool = True  # load the bundled sample trials on first start
    view3d: bool = True  # run the viser 3D view
    view3d_port: Port = 8080  # viser takes the next free port if this one is busy
    dask_scheduler: str = Field("", description="tcp://host:8786: run the jobs' tasks on "
                                "this Dask cluster", pattern=r"^(|(tcp|tls|ucx|inproc)://\S+)$")
    api_token: str = ""  # when set, every /api call needs it (Authorization: Bearer ...)
    frontend_dir: str = ""  # the dashboard's files, when not found where the package is

    @field_validator("data_dir")
    @classmethod
    def _default_dir(cls, v: str) -> str:
        return v or str(default_data_dir())

    @classmethod
    def settings_customise_sources(cls, settings_cls, init_settings, env_settings,
                                   dotenv_settings, file_secret_settings):
        """Only :meth:`from_env` reads the ``IPWEC_*`` variables: ``Settings(...)`` is
        what it is given (tests and library callers do not pick up a shell's token)."""
        return (init_settings, env_settings) if _FROM_ENV.get() else (init_settings,)

    @classmethod
    def from_env(cls, **overrides) -> "Settings":
        """The ``IPWEC_*`` variables (:meth:`env_names`), explicit ``overrides`` (not None)
        winning; SettingsError naming the variable (or option) and the rule it breaks."""
        given = {k: v for k, v in overrides.items() if v is not None}
        token = _FROM_ENV.set(True)
        try:
            return cls(**given)
        except ValidationError as exc:
            raise SettingsError("; ".join(_named(e, given) for e in exc.errors())) from None
        finally:
            _FROM_ENV.reset(token)

    @classmethod
    def env_names(cls) -> list[str]:
        """Every environment variable the server reads."""
        return [f"IPWEC_{name.upper()}" for name in cls.model_fields]


def _named(error: ErrorDetails, given: dict) -> str:
    """One validation error as "IPWEC_PORT: ... (got '80a0')" (or the option's name when
    the value came from the command line)."""
    field = str(error["loc"][0]) if error.get("loc") else "?"
    option = {"dask_scheduler": "scheduler"}.get(field, field).replace("_", "-")
    where = f"--{option}" if field in given else f"IPWEC_{field.upper()}"
    return f"{where}: {error['msg']} (got {error.get('input')!r})"
