"""Service settings: the one place that reads the environment (`ROBOMEMORY_*`).

Everything tunable — where the store lives, how big a body or a part may be, how many SPARQL
workers run, how logs look, and every bound on the work one request may cause — is a field
here, read once by pydantic-settings. Code below the service layer takes these values as
arguments and never reads the environment itself. Each bound answers with a 4xx problem that
names the setting to raise (`ROBOMEMORY_<FIELD>`), so a refused caller knows what to ask for.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

MiB = 1024 * 1024
GiB = 1024 * MiB
LogLevel = Literal["critical", "error", "warning", "info", "debug"]


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ROBOMEMORY_", populate_by_name=True)

    # ------------------------------------------------------------------ where and how
    #: store URL: `mongodb://host:port/db`, `sqlite:///dir` or a directory; default: `data`
    store: str | None = None
    #: directory of the embedded store
    data: str = "./var"
    #: SPARQL worker processes answering queries side by side
    sparql_workers: int = Field(2, ge=1)
    #: SPARQL queries that may wait for a busy worker; one more is answered 429 with Retry-After
    sparql_queue: int = Field(8, ge=0)
    #: memories whose pose lookups (frame tree + decoded buckets) stay warm in one app
    pose_services_kept: int = Field(32, ge=1)
    #: server processes of `robomemory serve` (each opens the store; SQLite in WAL mode or MongoDB)
    workers: int = Field(1, ge=1)
    #: most poses one batch request (`POST /memories/{id}/poses`) may ask for
    max_batch_poses: int = Field(5_000_000, ge=1)
    #: log level of the service and the CLI (`LOG_LEVEL` is accepted too)
    log_level: LogLevel = Field("info", validation_alias=AliasChoices("ROBOMEMORY_LOG_LEVEL", "LOG_LEVEL", "log_level"))
    #: one JSON object per log line instead of text
    log_json: bool = False

    # ------------------------------------------------------------------ access
    #: origins allowed to call the API from a browser (CORS); empty: CORS is off
    cors_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    #: host names (besides localhost, 127.0.0.0/8 and [::1]) a request's `Host` may name while
    #: authentication is off; any other is refused (421), so a DNS-rebinding page cannot reach
    #: an open server through a name of its own
    allowed_hosts: Annotated[list[str], NoDecode] = Field(default_factory=list)
    #: requests one token (or, with auth off, one client address) may make per minute; 429 beyond
    rate_limit: int = Field(6000, ge=1)
    #: file the first admin token is written to when a server starts on a store without tokens
    #: (the container's way to bind a public address); unset: no token is made
    bootstrap_token_file: str | None = None

    # ------------------------------------------------------------------ sizes
    #: largest request body accepted, bytes; one multipart part may be as large (a raised limit
    #: must admit one big `.npz` part: 36M pose samples are about 2 GB)
    max_body: int = Field(256 * MiB, gt=0)
    #: largest JSON document (a JSON body, or the JSON part of a multipart upload), bytes:
    #: decoded JSON costs ~15x its size in memory, so big arrays belong in `.npz` parts
    max_json: int = Field(32 * MiB, gt=0)
    #: pose + geometry samples one upload may hold
    max_samples: int = Field(50_000_000, gt=0)
    #: bytes the `.npz` parts of one upload may decompress to (checked before decompressing)
    max_npz_bytes: int = Field(2 * GiB, gt=0)
    #: bytes one import may decompress and unpack to in all: ROS 1 bag chunks (bz2, lz4), MCAP
    #: chunks (zstd, lz4), ROS 2 per-file/per-message zstd, zip/tar members (streamed, charged as they appear)
    max_decompressed_bytes: int = Field(2 * GiB, gt=0)
    #: decompressed bytes per uploaded byte, beyond `decompression_allowance`: an upload (import
    #: or `.npz` parts) may decompress to at most ratio x its size + allowance
    max_decompression_ratio: float = Field(32.0, gt=0)
    #: bytes any upload may decompress to whatever its ratio
    decompression_allowance: int = Field(64 * MiB, ge=0)
    #: bytes one bag or MCAP chunk (or one compressed ROS 2 message) may decompress to (read whole)
    max_chunk_bytes: int = Field(256 * MiB, gt=0)
    #: members one zipped or tarred bag folder may hold
    max_archive_members: int = Field(10_000, gt=0)
    #: bytes all uploads in this process may hold at once (decoded `.npz` arrays, the samples a
    #: bag import holds while reading); an upload that would pass it waits for others: 503 with
    #: Retry-After (413 when it alone is larger)
    max_inflight_bytes: int = Field(4 * GiB, gt=0)
    #: bytes the DTD entities of one XML file may expand to (nested and external ones are refused)
    max_xml_entity_bytes: int = Field(16 * MiB, gt=0)
    #: highest trajectory resampling rate, Hz
    max_rate: float = Field(1000.0, gt=0)
    #: pose samples one trajectory answer may hold (a resampled one, or the raw samples in its window)
    max_trajectory_samples: int = Field(200_000, gt=0)
    #: rows one query answer may hold (JSON query `limit`, SPARQL solutions)
    max_rows: int = Field(100_000, gt=0)
    #: memory ids (or entity ids) one query may name, after removing repeats
    max_query_ids: int = Field(1000, gt=0)
    #: columns of an inline ESEC (and of each chain compared)
    max_esec_columns: int = Field(2000, gt=0)

    # ------------------------------------------------------------------ times
    #: seconds a SPARQL query may run
    sparql_timeout: float = Field(10.0, gt=0)
    #: seconds a JSON query may run before it is interrupted
    query_timeout: float = Field(30.0, gt=0)
    #: seconds a client may take to send the request line and headers
    header_timeout: float = Field(10.0, gt=0)
    #: seconds a client may pause while sending a body (and take before its first byte)
    body_timeout: float = Field(30.0, gt=0)

    @field_validator("log_level", mode="before")
    @classmethod
    def _lower(cls, value: object) -> object:
        return value.lower() if isinstance(value, str) else value

    @field_validator("cors_origins", "allowed_hosts", mode="before")
    @classmethod
    def _comma_list(cls, value: object) -> object:
        if isinstance(value, str):
            return [v.strip() for v in value.split(",") if v.strip()]
        return value

    def store_url(self) -> str:
        return self.store or self.data

    @property
    def max_part(self) -> int:
        """Largest multipart part, bytes: as large as a whole body may be."""
        return self.max_body
