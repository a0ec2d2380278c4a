# Explicable study platform: migrate, import the shipped studies when the database is empty, serve.
#
#   docker build -t explicable .
#   docker run -p 8000:8000 -e SECRET_KEY="$(python3 -c 'import secrets; print(secrets.token_urlsafe(48))')" \
#              -v explicable-data:/srv/explicable/var explicable
#
# Settings are environment variables (see app/config.py): DATABASE_URL (default: a SQLite file in
# the /srv/explicable/var volume; postgresql+psycopg://user:pass@host/db for PostgreSQL),
# SECRET_KEY (required: the image runs with ENVIRONMENT=production, which refuses the
# development default), HOST, PORT.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ENVIRONMENT=production \
    HOST=0.0.0.0 \
    PORT=8000

WORKDIR /srv/explicable

# Dependencies first, so that code changes do not reinstall them.
COPY pyproject.toml README.md ./
COPY app/__init__.py app/__init__.py
COPY planner/__init__.py planner/__init__.py
RUN pip install .

COPY app app
COPY planner planner
COPY migrations migrations
COPY alembic.ini ./
COPY templates templates
COPY static static
COPY studies studies
RUN pip install --no-deps . \
    && useradd --system --home-dir /srv/explicable --shell /usr/sbin/nologin explicable \
    && mkdir -p var && chown explicable var

USER explicable
VOLUME ["/srv/explicable/var"]
EXPOSE 8000

HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD python -c "import os, urllib.request; urllib.request.urlopen(f'http://127.0.0.1:{os.environ.get(\"PORT\", \"8000\")}/healthz', timeout=4)"

CMD ["sh", "-c", "explicable db upgrade && explicable study import --if-empty studies/car studies/delivery && exec explicable serve"]
