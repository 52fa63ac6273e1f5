"""Service settings: embedded defaults, overridden by a TOML settings file, then by QUADFTC_*
environment variables, then by command-line options (highest).

    QUADFTC_HOST, QUADFTC_PORT, QUADFTC_DATA (the data directory), QUADFTC_TOKEN, QUADFTC_VISER_PORT,
    QUADFTC_MAX_LIVE_RUNS, QUADFTC_MAX_UPLOAD_BYTES, ...; QUADFTC_CONFIG names the settings file
    (default ~/.config/quadftc/settings.toml, read only if it exists).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr
from pydantic_settings import BaseSettings, SettingsConfigDict, TomlConfigSettingsSource

MIB = 1024 * 1024
MAX_LIVE_RUNS_RANGE = (1, 256)  # the bounds of max_live_runs (also checked by `quadftc serve --max-live-runs`)


def default_data_dir() -> Path:
    root = os.environ.get("XDG_DATA_HOME") or os.path.expanduser("~/.local/share")
    return Path(root) / "quadftc"


def settings_file() -> Path:
    return Path(os.environ.get("QUADFTC_CONFIG") or os.path.expanduser("~/.config/quadftc/settings.toml"))


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="QUADFTC_", extra="ignore", validate_by_name=True)

    host: str = Field("127.0.0.1", description="address the HTTP API binds to")
    allowed_hosts: list[str] = Field(
        default_factory=list,
        description="names the service is reached by, besides the loopback names and `host` (the Host "
        "header of every request must be one of them; '*.example.com' patterns allowed)",
    )
    allowed_origins: list[str] = Field(
        default_factory=list,
        description="web origins (e.g. https://ops.example.com) allowed besides the service's own to call the "
        "API, open its streams and the 3D view from a browser",
    )
    port: int = Field(8000, ge=0, le=65535, description="HTTP port (0: any free port, reported at start-up)")
    data_dir: Path = Field(
        default_factory=default_data_dir,
        validation_alias="QUADFTC_DATA",
        description="the database and uploaded FMUs",
    )
    token: SecretStr | None = Field(None, description="bearer token required by every state-changing endpoint")
    viser_port: int | None = Field(
        0,
        ge=0,
        le=65535,
        description="loopback port of the 3D view's own server (0: any free one; None: no view); browsers open "
        "the view through the service's port at /view/",
    )
    zenoh_listen: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:0"],
        description="endpoints of the embedded Zenoh peer, where plant nodes connect (port 0: a free port, "
        "printed at start-up; a taken port is an error; beyond loopback only tls/...)",
    )
    zenoh_connect: list[str] = Field(default_factory=list, description="Zenoh endpoints to connect to")
    zenoh_credentials: Path | None = Field(
        None,
        description="bus credentials file (one line user:password) that plant nodes present; default: "
        "bus/credentials in the data directory, made (0600) on first start",
    )
    zenoh_plants: list[str] = Field(
        default_factory=list,
        description="plant names that each get a bus user of their own (a line in the credentials file and "
        "bus/plants/NAME beside it, made on start): a plant node presenting it is confined to its own runs",
    )
    zenoh_tls_certificate: Path | None = Field(
        None, description="certificate a tls/ listener presents (default: made in the data directory's bus/tls)"
    )
    zenoh_tls_key: Path | None = Field(None, description="private key of zenoh_tls_certificate")
    zenoh_tls_ca: Path | None = Field(
        None, description="certificate tls/ connect endpoints are checked against (default: bus/tls/ca.pem)"
    )
    engine: Literal["process", "inproc"] = Field(
        "process", description="process: each run's plant node in its own process over Zenoh; inproc: in a thread"
    )
    realtime_loops: Literal["own-process", "service"] = Field(
        "own-process",
        description="with the process engine, where a real-time run's controller loops run: own-process: "
        "with its plant in a process of their own (the service's interpreter only takes the rows); service: "
        "in the service's interpreter (one core for the loops of every run)",
    )
    max_live_runs: int = Field(
        20,
        ge=MAX_LIVE_RUNS_RANGE[0],
        le=MAX_LIVE_RUNS_RANGE[1],
        description="runs flying at once; a POST /api/runs beyond it is a 409 (each live run is a process "
        "of its own: its plant, and for a real-time run its loops too)",
    )
    max_body_bytes: int = Field(1 * MIB, ge=1024, description="largest JSON request body")
    max_upload_bytes: int = Field(64 * MIB, ge=1024, description="largest FMU upload (the file; base64 is 4/3 of it)")
    max_unpacked_bytes: int = Field(
        64 * MIB, ge=1024, description="largest total size an uploaded FMU unpacks to (each run unpacks its own copy)"
    )
    max_stored_runs: int = Field(1000, ge=1, description="runs kept in the database, live or ended")
    max_stored_bytes: int = Field(
        4096 * MIB, ge=64 * 1024, description="database space the runs may use (its pages in use, not its file size)"
    )
    prune_oldest_runs: bool = Field(
        True,
        description="at a storage limit, a new run deletes the oldest ended runs to make room (false: it is "
        "refused with a 507 instead)",
    )
    max_stream_subscribers: int = Field(16, ge=1, description="live streams (WebSocket or SSE) open on one run")
    max_concurrency: int = Field(
        256, ge=8, description="connections and requests in flight at once; more are answered 503 (uvicorn)"
    )
    flush_rows: int = Field(50, ge=1, description="telemetry rows per database batch")
    flush_interval_s: float = Field(1.0, gt=0, description="longest wall time between database batches [s]")
    metrics_interval_s: float = Field(
        1.0,
        gt=0,
        description="how often live metrics are recomputed [s] (less often in long flights, where that costs more)",
    )
    fmu_check_timeout_s: float = Field(120.0, gt=0, description="time allowed to load an uploaded FMU [s]")
    campaign_scheduler: str | None = Field(
        None, description="Dask scheduler the campaigns fly on, e.g. tcp://host:8786 (None: a local cluster)"
    )
    campaign_workers: int | None = Field(None, ge=1, le=256, description="local campaign workers (None: the cores)")
    max_campaign_flights: int = Field(10_000, ge=1, le=100_000, description="largest campaign the service accepts")
    shutdown_timeout_s: float = Field(30.0, gt=0, description="time a run's worker gets to end at shutdown [s]")

    @classmethod
    def settings_customise_sources(
        cls, settings_cls, init_settings, env_settings, dotenv_settings, file_secret_settings
    ):
        return (init_settings, env_settings, TomlConfigSettingsSource(settings_cls, toml_file=settings_file()))

    @property
    def db_path(self) -> Path:
        return self.data_dir / "quadftc.sqlite3"

    @property
    def bus_dir(self) -> Path:
        """The bus credentials and certificates the service makes itself."""
        return self.data_dir / "bus"

    @property
    def plants_dir(self) -> Path:
        return self.data_dir / "plants"

    @property
    def auth_enabled(self) -> bool:
        return self.token is not None and bool(self.token.get_secret_value())
