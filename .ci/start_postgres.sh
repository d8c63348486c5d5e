#!/usr/bin/env bash
# Start a throwaway PostgreSQL server on 127.0.0.1:54329 with database "optuna" (user sb3f).
set -euo pipefail
PGBIN=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1 || true)
if [ -z "$PGBIN" ] || [ ! -x "$PGBIN/postgres" ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq && apt-get install -y -qq postgresql >/dev/null
  PGBIN=$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)
fi
DATA=$(mktemp -d /tmp/sb3f_pg.XXXXXX)
chown postgres:postgres "$DATA"
runuser -u postgres -- "$PGBIN/initdb" -D "$DATA" -A trust -U postgres >/dev/null
runuser -u postgres -- "$PGBIN/pg_ctl" -D "$DATA" -l "$DATA/server.log" -w \
  -o "-h 127.0.0.1 -p 54329 -k $DATA" start >/dev/null
psql -h 127.0.0.1 -p 54329 -U postgres -qc "CREATE USER sb3f WITH PASSWORD 'sb3f';"
psql -h 127.0.0.1 -p 54329 -U postgres -qc "CREATE DATABASE optuna OWNER sb3f;"
echo "PostgreSQL ready on 127.0.0.1:54329 (data $DATA)"
