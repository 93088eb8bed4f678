# RefBike web service image: the package installed as a wheel (UI and migrations are package data),
# the refbike command. docker-compose.yml runs the same commands as scripts/stack-smoke.sh.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    REFBIKE_DATA_DIR=/data

WORKDIR /src
COPY pyproject.toml README.md ./
COPY backend ./backend
COPY frontend ./frontend
COPY device_bridge ./device_bridge
COPY migrations ./migrations
# not editable: the image runs the installed package, the sources are removed
RUN pip install . \
    && rm -rf /src \
    && useradd --system --uid 10001 --home-dir /app refbike \
    && mkdir -p /app /data && chown refbike /data
WORKDIR /app
COPY alembic.ini ./
USER refbike
EXPOSE 8000
# docker-compose.yml runs `alembic upgrade head` first; standalone, `refbike serve` migrates itself
CMD ["refbike", "serve", "--host", "0.0.0.0", "--port", "8000"]
