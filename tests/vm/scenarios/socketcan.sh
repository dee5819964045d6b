#!/bin/sh
# The VM tier's SocketCAN boot: every SocketCAN scenario in one go, results into $1 (see tests/vm/vmharness.py).
# Runs inside vcan-vm's chroot mode, or natively as root on a kernel with vcan.
#   socketcan.sh RESULTS PYTHON REPO BACKEND [SCENARIO...]
RESULTS=$1 PY=$2 REPO=$3 BACKEND=$4
shift 4
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 PYTHONUNBUFFERED=1
cd "$REPO" || exit 2
exec "$PY" "$REPO/tests/vm/scenarios/socketcan.py" --results "$RESULTS" --python "$PY" --backend "$BACKEND" "$@"
