# RefBike web service image: the package (editable, so migrations/ sits beside it), the refbike command.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    REFBIKE_DATA_DIR=/data

WORKDIR /app
COPY pyproject.toml alembic.ini ./
COPY backend ./backend
COPY frontend ./frontend
COPY device_bridge ./device_bridge
COPY migrations ./migrations
RUN pip install -e . \
    && useradd --system --uid 10001 --home-dir /app refbike \
    && mkdir -p /data && chown refbike /data
USER refbike
EXPOSE 8000
# docker-compose.yml runs `alembic upgrade head` first; standalone, `refbike serve` migrates itself
CMD ["refbike", "serve", "--host", "0.0.0.0", "--port", "8000"]
