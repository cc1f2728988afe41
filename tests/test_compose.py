"""docker-compose cannot run here (no Docker engine); check its wiring instead."""

from __future__ import annotations

import tomllib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_mongo_service_has_volume_and_healthcheck():
    mongo = compose()["services"]["mongo"]
    assert mongo["image"].startswith("mongo:")
    assert any(v.endswith(":/data/db") for v in mongo["volumes"])
    assert "ping" in " ".join(mongo["healthcheck"]["test"])
    assert "mongo-data" in compose()["volumes"]


def test_api_waits_for_healthy_mongo_and_uses_it():
    api = compose()["services"]["api"]
    assert api["build"] == "."
    assert api["environment"]["ROBOMEMORY_STORE"] == "mongodb://mongo:27017/robomemory"
    assert api["depends_on"]["mongo"]["condition"] == "service_healthy"
    assert "127.0.0.1:8000:8000" in api["ports"]  # published on this machine only


def test_api_binds_all_container_addresses_only_with_a_token():
    api = compose()["services"]["api"]
    assert "0.0.0.0" in api["command"]  # refused without tokens: the service makes the first one
    assert api["environment"]["ROBOMEMORY_BOOTSTRAP_TOKEN_FILE"].startswith("/data/")
    assert any(v.endswith(":/data") for v in api["volumes"])


def test_dockerfile_installs_the_project_and_serves():
    text = (ROOT / "Dockerfile").read_text()
    assert "pip install" in text and "constraints.txt" in text
    assert "robomemory" in text and "serve" in text
    for package in ("core", "ontology", "parsers", "memories", "service"):
        assert f"COPY {package} {package}" in text


def test_api_does_not_reingest_samples_and_samples_are_behind_a_profile():
    services = compose()["services"]
    assert "--samples" not in services["api"]["command"]
    samples = services["samples"]
    assert samples["profiles"] == ["samples"] and samples["command"][:2] == ["robomemory", "samples"]
    assert samples["environment"] == services["api"]["environment"]


def test_dockerfile_is_multi_stage_non_root_with_dependencies_before_sources():
    lines = [line.strip() for line in (ROOT / "Dockerfile").read_text().splitlines()]
    assert sum(line.startswith("FROM ") for line in lines) == 3
    users = [line.split()[1] for line in lines if line.startswith("USER ")]
    assert users and users[-1] not in ("root", "0")
    first_source = min(i for i, line in enumerate(lines) if line.startswith("COPY core"))
    deps = min(i for i, line in enumerate(lines) if "pip install" in line and "constraints.txt" in line)
    assert deps < first_source, "dependencies are installed before the sources are copied"


def test_the_image_builds_and_installs_the_dashboards_plotly():
    lines = [line.strip() for line in (ROOT / "Dockerfile").read_text().splitlines()]
    stage = lines.index(next(line for line in lines if line.startswith("FROM node:")))
    assert any("npm ci" in line for line in lines[stage:]) and "RUN node build.js" in lines
    copy = lines.index("COPY --from=plotly /plotly/dist service/plotly_bundle/dist")
    install = max(i for i, line in enumerate(lines) if "pip install" in line and "--no-deps" in line)
    assert lines.index("COPY service service") < copy < install  # into the package before it is installed
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["service"]
    assert "plotly_bundle/dist/*" in data
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert "**/node_modules" in ignored and ".venv" in ignored


# ------------------------------------------------------------------ profile `scale`
SCALE = ("mongo-1", "mongo-2", "mongo-3", "mongo-init", "api-replica", "lb")


def test_the_api_runs_several_workers():
    command = compose()["services"]["api"]["command"]
    assert command[:2] == ["robomemory", "serve"] and "--workers" in command


def test_scale_services_are_behind_the_profile_and_the_default_stack_is_not():
    services = compose()["services"]
    for name in SCALE:
        assert services[name]["profiles"] == ["scale"], name
    for name in ("mongo", "api"):
        assert "profiles" not in services[name]


def test_a_three_node_replica_set_with_an_init_container():
    services = compose()["services"]
    members = [services[f"mongo-{i}"] for i in (1, 2, 3)]
    volumes = set()
    for m in members:
        assert m["image"].startswith("mongo:")
        assert m["command"][:3] == ["mongod", "--replSet", "rs0"] and "--bind_ip_all" in m["command"]
        assert "ping" in " ".join(m["healthcheck"]["test"])
        (volume,) = m["volumes"]
        assert volume.endswith(":/data/db")
        volumes.add(volume.split(":")[0])
    assert len(volumes) == 3 and volumes <= set(compose()["volumes"])
    init = services["mongo-init"]
    assert init["image"].startswith("mongo:") and init["restart"] == "no"
    assert {n: d["condition"] for n, d in init["depends_on"].items()} == dict.fromkeys(SCALE[:3], "service_healthy")
    script = " ".join(init["command"])
    assert "rs.initiate" in script and "rs.status" in script, "initiated once, idempotently"
    for i in (1, 2, 3):
        assert f'host: "mongo-{i}:27017"' in script
    assert '_id: "rs0"' in script


def test_replicas_use_the_replica_set_with_write_concern_and_read_preference_from_the_url():
    from pymongo import uri_parser

    api = compose()["services"]["api-replica"]
    url = uri_parser.parse_uri(api["environment"]["ROBOMEMORY_STORE"])
    assert sorted(url["nodelist"]) == [(f"mongo-{i}", 27017) for i in (1, 2, 3)]
    options = {k.lower(): v for k, v in url["options"].items()}
    assert options["replicaset"] == "rs0" and options["w"] == "majority"
    assert options["readpreference"] == "primary", "read-your-writes across replicas"
    assert url["database"] == "robomemory"
    assert api["depends_on"] == {"mongo-init": {"condition": "service_completed_successfully"}}
    assert "ports" not in api, "replicas are reached through the balancer only"
    assert str(api["deploy"]["replicas"]).startswith("${API_REPLICAS")
    assert "/health" in " ".join(api["healthcheck"]["test"])


def test_the_balancer_is_the_official_nginx_with_health_checks_over_the_replicas():
    lb = compose()["services"]["lb"]
    assert lb["image"].startswith("nginx:")
    (mount,) = lb["volumes"]
    source, target, _ = mount.split(":")
    conf = (ROOT / source).read_text()
    assert target == "/etc/nginx/conf.d/default.conf"
    assert "server api-replica:8000 resolve" in conf and "max_fails=" in conf and "fail_timeout=" in conf
    assert "proxy_next_upstream" in conf and "resolver 127.0.0.11" in conf
    assert "proxy_pass http://robomemory_api" in conf
    assert lb["depends_on"] == {"api-replica": {"condition": "service_healthy"}}
    assert "/health" in " ".join(lb["healthcheck"]["test"])
    assert lb["ports"] and lb["ports"][0].endswith(":80")
