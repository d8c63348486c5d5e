#!/usr/bin/env bash
# Start a throwaway PostgreSQL server on 127.0.0.1 (first free port from 54329) with database
# "optuna" owned by user sb3f; prints the connection URL as its last line.
set -euo pipefail
PGBIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)
if [ -z "$PGBIN" ] || [ ! -x "$PGBIN/postgres" ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2 && apt-get install -y -qq postgresql >/dev/null
  PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
fi
PORT=54329
while (exec 3<>"/dev/tcp/127.0.0.1/$PORT") 2>/dev/null; do PORT=$((PORT + 1)); done
DATA=$(mktemp -d /tmp/sb3f_pg.XXXXXX)
chown postgres:postgres "$DATA"
runuser -u postgres -- "$PGBIN/initdb" -D "$DATA" -A trust -U postgres >/dev/null
runuser -u postgres -- "$PGBIN/pg_ctl" -D "$DATA" -l "$DATA/server.log" -w \
  -o "-h 127.0.0.1 -p $PORT -k $DATA" start >/dev/null
psql -h 127.0.0.1 -p "$PORT" -U postgres -qc "CREATE USER sb3f WITH PASSWORD 'sb3f';"
psql -h 127.0.0.1 -p "$PORT" -U postgres -qc "CREATE DATABASE optuna OWNER sb3f;"
echo "PostgreSQL ready on 127.0.0.1:$PORT (data $DATA)" >&2
echo "postgresql://sb3f:sb3f@127.0.0.1:$PORT/optuna"
