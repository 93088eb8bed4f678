#!/usr/bin/env bash
# The docker-compose stack, natively on this machine (no container engine needed): the compose
# services' own commands, all on 127.0.0.1 with free ports, then the lab's path through the API
# (scripts/stack_smoke_api.py). Stops everything it started, whatever happens.
#
#   PostgreSQL   the server on 127.0.0.1:5432, database refbike_smoke (dropped and made anew)
#   migrate      alembic upgrade head
#   web          refbike serve --workers 2 --no-migrate, jobs out of process
#   worker       python -m refbike.service.jobs
#   dask         dask scheduler + two dask worker (the local cluster's settings, dask_env)
#   bike         python -m device_bridge.simbike (the device the table is pushed to)
#
# Usage: scripts/stack-smoke.sh [PYTHON]   (default .venv/bin/python); logs go to $SMOKE_LOGS
# (default a temporary folder, printed on failure). Exit 0 when every job ended succeeded.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${1:-$ROOT/.venv/bin/python}
BIN=$(dirname "$PY")
DATA=${SMOKE_DATA:-$ROOT/../shared/data/sbw-thesis-2024}
PG=${SMOKE_PG:-postgresql://postgres@127.0.0.1:5432}
DB=refbike_smoke
LOGS=${SMOKE_LOGS:-$(mktemp -d -t refbike-smoke-XXXXXX)}
PIDS=()

say() { echo "stack-smoke: [${SECONDS}s] $*"; }

stop_all() {  # SIGTERM to each, then up to 10 s for all of them before SIGKILL
  local pid
  for pid in "$@"; do kill "$pid" 2>/dev/null || true; done
  for pid in "$@"; do
    for _ in $(seq 1 100); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -9 "$pid" 2>/dev/null; then say "process $pid needed SIGKILL"; fi
  done
}

cleanup() {
  local rc=$?
  local pid
  stop_all "${PIDS[@]:1}"       # everything but the scheduler, then the scheduler its workers leave
  stop_all "${PIDS[@]:0:1}"
  psql "$PG/postgres" -qAtc "DROP DATABASE IF EXISTS $DB WITH (FORCE)" >/dev/null 2>&1 || true
  if [ "$rc" -ne 0 ]; then
    say "FAILED (exit $rc); logs in $LOGS:"
    tail -n 15 "$LOGS"/*.log 2>/dev/null || true
  elif [ -z "${SMOKE_LOGS:-}" ]; then
    rm -rf "$LOGS"
  fi
  say "stopped ${#PIDS[@]} processes"
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

free_port() { "$PY" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

wait_for() {  # wait_for WHAT SECONDS COMMAND...: until COMMAND succeeds
  local what=$1 seconds=$2; shift 2
  for _ in $(seq 1 $((seconds * 5))); do
    if "$@" >/dev/null 2>&1; then return 0; fi
    sleep 0.2
  done
  say "$what did not come up in ${seconds} s"; return 1
}

start() {  # start NAME COMMAND...: in the background, output to $LOGS/NAME.log
  local name=$1; shift
  "$@" >"$LOGS/$name.log" 2>&1 &
  PIDS+=($!)
}

[ -d "$DATA" ] || { say "no thesis recordings at $DATA"; exit 2; }
psql "$PG/postgres" -qAtc "SELECT 1" >/dev/null || { say "PostgreSQL is not answering at $PG"; exit 2; }
psql "$PG/postgres" -qAtc "DROP DATABASE IF EXISTS $DB WITH (FORCE)" >/dev/null
psql "$PG/postgres" -qAtc "CREATE DATABASE $DB" >/dev/null
export DATABASE_URL="postgresql+psycopg://${PG#postgresql://}/$DB"
export REFBIKE_LOG_LEVEL=info
WEB=$(free_port); SCHED=$(free_port)
SCHEDULER=tcp://127.0.0.1:$SCHED
say "database $DB, web :$WEB, scheduler $SCHEDULER, logs $LOGS"

# started first, as they take longest to come up: the scheduler (its settings are the workers')
# and the simulated bike the gain table goes to
mapfile -t DASK_ENV < <("$PY" -m refbike.sensitivity.dask_env)
start dask-scheduler env "${DASK_ENV[@]}" "$BIN/dask" scheduler --host 127.0.0.1 --port "$SCHED" --no-dashboard
start simbike "$PY" -m device_bridge.simbike --listen socket://127.0.0.1:0

# migrate (compose: web's first command), from the folder holding alembic.ini
(cd "$ROOT" && "$BIN/alembic" upgrade head) >"$LOGS/migrate.log" 2>&1
ADMIN=smoke-admin
PASSWORD=$("$BIN/refbike" users create "$ADMIN" --role admin --json | "$PY" -c 'import json, sys; print(json.load(sys.stdin)["password"])')

# the Dask cluster: the same settings as the local cluster (compose: dask-scheduler, dask-worker x2)
wait_for "the Dask scheduler" 60 "$PY" -c "import socket; socket.create_connection(('127.0.0.1', $SCHED), 1)"
for n in 1 2; do
  start "dask-worker-$n" env "${DASK_ENV[@]}" "$BIN/dask" worker "$SCHEDULER" --host 127.0.0.1 --nthreads 1 --no-nanny --no-dashboard --name "worker-$n"
done

# web (jobs out of process) and the job worker (compose: web, worker)
REFBIKE_JOBS_IN_PROCESS=false start web "$BIN/refbike" serve --host 127.0.0.1 --port "$WEB" --workers 2 --no-migrate
REFBIKE_JOBS_THREADS=2 REFBIKE_DASK_SCHEDULER=$SCHEDULER start worker "$PY" -m refbike.service.jobs

wait_for "the simulated bike" 60 grep -q "simbike listening on" "$LOGS/simbike.log"
BIKE_URL=$(sed -n 's/^simbike listening on //p' "$LOGS/simbike.log" | head -n 1)

say "started; waiting for the web service and the Dask workers"
wait_for "the web service" 90 "$PY" -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:$WEB/api/health', timeout=2)"
wait_for "two Dask workers" 90 "$PY" -c "
import sys
from distributed import Client
with Client('$SCHEDULER', timeout='5s') as c:
    sys.exit(len(c.scheduler_info()['workers']) != 2)"
say "stack up: $((${#PIDS[@]})) processes"

"$PY" "$ROOT/scripts/stack_smoke_api.py" "http://127.0.0.1:$WEB" "$ADMIN" "$PASSWORD" "$BIKE_URL" "$SCHEDULER" "$DATA"
say "passed"
