#!/bin/sh
# The VM tier's systemd boot: every systemd scenario in one go, results into $1 (see tests/vm/vmharness.py).
# Runs as root inside vcan-vm --systemd (from its oneshot unit), or natively with GEARCAN_VM_SYSTEMD=native.
#   systemd.sh RESULTS PYTHON REPO BACKEND [SCENARIO...]
RESULTS=$1 PY=$2 REPO=$3 BACKEND=$4
shift 4
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 PYTHONUNBUFFERED=1
cd "$REPO" || exit 2
exec "$PY" "$REPO/tests/vm/scenarios/systemd.py" --results "$RESULTS" --python "$PY" --backend "$BACKEND" "$@"
