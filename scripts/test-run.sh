#!/usr/bin/env bash
# `make test`: the whole suite, ordered so that no core waits (docs/testing.md).
#
# 1. The default bundle's BTF materials (the longest piece of a cold run, ~500 s on one core)
#    start building at once, in the background (scripts/test_materials.py; its output goes to
#    out/test-logs/materials.log), while the browser tools are installed and the suite runs.
# 2. The test workers run every test that does not need those materials first; the ones that
#    do come last (tests/conftest.py) and wait for the background build's status, never
#    starting a second build: a failed build fails them, naming the log, and fails this script.
# 3. The test steps run at a slightly lower priority (nice +$TAKIGI_TEST_NICE, default 3; 0:
#    none) than the background build: on a 2-core machine the build then has a core to itself
#    and ends before the workers run out of other tests, so the tests that wait for it start
#    sooner (docs/testing.md, "Time budget").
# 4. Warm: the background build finds the cache and ends within seconds.
set -uo pipefail
cd "$(dirname "$0")/.."
VPY=${VPY:-.venv/bin/python}
LOGS=out/test-logs
mkdir -p "$LOGS"
STATUS="$LOGS/materials.status.json"
LOG="$LOGS/materials.log"
rm -f "$STATUS" "$LOGS"/timeline-*.tsv
# one BLAS thread per process: two test workers and the material build already share two
# cores, and OpenBLAS's extra threads spin on a busy core (the pyramid refine's batched
# products: 20 s CPU with one thread, 78 s with two, beside the other work)
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"

"$VPY" scripts/test_materials.py "$STATUS" >"$LOG" 2>&1 &
MAT_PID=$!
export TAKIGI_TEST_MATERIALS_STATUS="$PWD/$STATUS" TAKIGI_TEST_MATERIALS_LOG="$PWD/$LOG" \
       TAKIGI_TEST_MATERIALS_PID="$MAT_PID"
echo "[test] default materials building in the background (pid $MAT_PID): $LOG" >&2
# an interrupted run (Ctrl-C, a failed step) does not leave the build running: it resumes next time
trap 'kill "$MAT_PID" 2>/dev/null' EXIT

NICE=(nice -n "${TAKIGI_TEST_NICE:-3}")
rc=0
bash scripts/test-setup.sh || rc=$?
if [ "$rc" -eq 0 ]; then
  "${NICE[@]}" "$VPY" scripts/test_vector_widths.py -n 2 -q || rc=$?
fi
if [ "$rc" -eq 0 ]; then
  # one line per test, per worker (tests/conftest.py): scripts/test_timeline.py summarises it
  TAKIGI_TEST_TIMELINE="$PWD/$LOGS" "${NICE[@]}" "$VPY" -m pytest -n 2 --durations=15 "$@" || rc=$?
fi

stopped=0
if [ "$rc" -ne 0 ] && kill -0 "$MAT_PID" 2>/dev/null; then
  echo "[test] a step failed (exit $rc); stopping the background material build (it resumes next time)" >&2
  kill "$MAT_PID" 2>/dev/null
  stopped=1
fi
wait "$MAT_PID"
mrc=$?
trap - EXIT
if [ "$rc" -eq 0 ] && [ "$mrc" -ne 0 ]; then
  rc=1
fi
if [ "$stopped" -eq 1 ]; then
  :
elif [ "$mrc" -ne 0 ]; then
  echo "[test] the background build of the default materials FAILED (exit $mrc); the end of $LOG:" >&2
  tail -n 40 "$LOG" >&2
else
  grep -h "^\[materials\] ready" "$LOG" >&2 || true
fi
"$VPY" scripts/test_timeline.py "$LOGS" --top 8 >&2 || true
exit "$rc"
