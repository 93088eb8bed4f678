# RefBike with PostgreSQL.
#   POSTGRES_PASSWORD=$(openssl rand -hex 16) docker compose up -d
#   docker compose run --rm web refbike users create NAME --role admin   # the first admin (prints its password)
# There is no default password: without POSTGRES_PASSWORD the database container refuses to start.
# The web service runs `alembic upgrade head` before it serves; background jobs run in `worker`.
# Every service runs the command scripts/stack-smoke.sh runs natively (there on 127.0.0.1).
# The Dask scheduler and its workers live on the internal network `dask`: nothing of it is
# published, and only the job worker (also on `dask`) can reach the scheduler.

x-app: &app
  build: .
  image: refbike:latest
  environment:
    DATABASE_URL: postgresql+psycopg://refbike:${POSTGRES_PASSWORD:-}@db:5432/refbike
    REFBIKE_LOG_LEVEL: info
  depends_on:
    db:
      condition: service_healthy
  restart: unless-stopped
  networks: [backend]

# the local cluster's settings (python -m refbike.sensitivity.dask_env prints them; a test compares)
x-dask-env: &dask-env
  DASK_DISTRIBUTED__ADMIN__SYSTEM_MONITOR__INTERVAL: 5s
  DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL: 1s
  DASK_DISTRIBUTED__WORKER__MEMORY__MONITOR_INTERVAL: 1s
  DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED: "False"
  MKL_NUM_THREADS: "1"
  OMP_NUM_THREADS: "1"
  OPENBLAS_NUM_THREADS: "1"

services:
  db:
    image: postgres:16
    environment:
      POSTGRES_USER: refbike
      POSTGRES_DB: refbike
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U refbike -d refbike"]
      interval: 5s
      timeout: 5s
      retries: 10
      start_period: 10s
    restart: unless-stopped
    networks: [backend]

  web:
    <<: *app
    # migrate first, then serve; background jobs go to the worker service
    command: ["sh", "-c", "alembic upgrade head && exec refbike serve --host 0.0.0.0 --port 8000 --workers 2 --no-migrate"]
    environment:
      DATABASE_URL: postgresql+psycopg://refbike:${POSTGRES_PASSWORD:-}@db:5432/refbike
      REFBIKE_LOG_LEVEL: info
      REFBIKE_JOBS_IN_PROCESS: "false"
      REFBIKE_COOKIE_SECURE: "${REFBIKE_COOKIE_SECURE:-false}"
    ports:
      - "127.0.0.1:8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s

  worker:
    <<: *app
    command: ["python", "-m", "refbike.service.jobs"]
    environment:
      DATABASE_URL: postgresql+psycopg://refbike:${POSTGRES_PASSWORD:-}@db:5432/refbike
      REFBIKE_LOG_LEVEL: info
      REFBIKE_JOBS_THREADS: "2"
      # sensitivity studies and diagnoses run their tasks on the Dask cluster below
      REFBIKE_DASK_SCHEDULER: tcp://dask-scheduler:8786
    networks: [backend, dask]
    depends_on:
      db:
        condition: service_healthy
      web:
        condition: service_healthy
      dask-scheduler:
        condition: service_started

  dask-scheduler:
    image: refbike:latest
    build: .
    command: ["dask", "scheduler", "--port", "8786", "--no-dashboard"]
    environment: *dask-env
    networks: [dask]
    restart: unless-stopped

  dask-worker:
    image: refbike:latest
    build: .
    command: ["dask", "worker", "tcp://dask-scheduler:8786", "--nthreads", "1", "--no-nanny", "--no-dashboard"]
    environment: *dask-env
    networks: [dask]
    deploy:
      replicas: 2
    depends_on:
      - dask-scheduler
    restart: unless-stopped

networks:
  backend:
  dask:
    internal: true  # no route out and nothing published: only the services on it reach the scheduler

volumes:
  pgdata:
