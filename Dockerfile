# Three stages: the plotly stage builds the dashboards' Plotly modules from the pinned npm lock
# (service/plotly_bundle); the build stage installs the dependencies (before any source, so a
# source change reuses that layer) and then the project, those modules included, into a
# virtualenv; the runtime stage copies the virtualenv and runs as an unprivileged user.
FROM node:22-bookworm-slim AS plotly
WORKDIR /plotly
COPY service/plotly_bundle/package.json service/plotly_bundle/package-lock.json ./
RUN npm ci --ignore-scripts --no-audit --no-fund --loglevel=error
COPY service/plotly_bundle/traces.json service/plotly_bundle/build.js ./
RUN node build.js

FROM python:3.11-slim-bookworm AS build
WORKDIR /src
COPY pyproject.toml constraints.txt README.md ./
RUN python -m venv /opt/venv \
    && /opt/venv/bin/pip install --no-cache-dir --upgrade pip \
    && /opt/venv/bin/pip install --no-cache-dir -c constraints.txt \
       $(python -c "import tomllib; print(' '.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))")
COPY core core
COPY ontology ontology
COPY parsers parsers
COPY memories memories
COPY service service
COPY --from=plotly /plotly/dist service/plotly_bundle/dist
RUN /opt/venv/bin/pip install --no-cache-dir --no-deps -c constraints.txt .

FROM python:3.11-slim-bookworm
# libgomp: the OpenMP runtime of the numeric wheels; a Java runtime: the OWL reasoner (HermiT).
# The image installs the project's dependencies without extras: no Rerun export (its 406 names the extra).
RUN apt-get update && apt-get install -y --no-install-recommends libgomp1 default-jre-headless \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --create-home --uid 10001 robomemory \
    && mkdir /data && chown robomemory /data
COPY --from=build /opt/venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH \
    ROBOMEMORY_DATA=/data
USER robomemory
WORKDIR /home/robomemory
VOLUME /data
# binding all container addresses needs authentication on: the first start writes an admin token here
ENV ROBOMEMORY_BOOTSTRAP_TOKEN_FILE=/data/admin.token
EXPOSE 8000
HEALTHCHECK CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health')"
CMD ["robomemory", "serve", "--host", "0.0.0.0", "--port", "8000"]
