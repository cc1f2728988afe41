"""Service settings, read from the environment (ROBOMEMORY_*)."""

from __future__ import annotations

from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ROBOMEMORY_")

    #: store URL: `mongodb://host:port/db`, `sqlite:///dir` or a directory; default: `data`
    store: str | None = None
    #: directory of the embedded store
    data: str = "./var"
    #: largest request body accepted, bytes (default 256 MiB)
    max_body: int = 256 * 1024 * 1024
    #: seconds a SPARQL query may run
    sparql_timeout: float = 10.0

    def store_url(self) -> str:
        return self.store or self.data
