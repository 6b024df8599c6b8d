#!/usr/bin/env bash
# Installs what the browser tests need and the Python venv does not hold: Debian's
# chromium (WebGL2 through SwiftShader) and ffmpeg, the viewer's pinned npm packages and
# its build, and bpy in its own venv.
#
# The three installs are independent (apt, npm, pip; each mostly waits on the network or
# the disk), so they run side by side, each into its own log under out/test-logs/, printed
# in order once all have ended, with each one's wall time (docs/testing.md, "Time budget").
# Run one after the other they took 83 + 6 + 24 s on a fresh machine.
set -uo pipefail
cd "$(dirname "$0")/.."
LOGS=out/test-logs
mkdir -p "$LOGS"

# Debian's chromium, and ffmpeg (`takigi render --video` muxes frames and audio with it,
# docs/music.md): one `apt-get update`, one install for whichever is missing
debian() {
  local need=()
  command -v chromium >/dev/null 2>&1 || need+=(chromium)
  command -v ffmpeg >/dev/null 2>&1 || need+=(ffmpeg)
  [ "${#need[@]}" -eq 0 ] && return 0
  echo "[test-setup] installing Debian ${need[*]}"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need[@]}" >/dev/null
}

# the viewer (viewer/dist) from its pinned npm packages: the browser tests need it, so a
# failure here fails make test
viewer() { bash scripts/viewer-build.sh; }

# Blender as a Python module for the Blender import tests (tests/export/test_blender.py):
# its own venv, since bpy pins numpy 1.26 (requirements-bpy.lock). A failed install leaves
# those tests skipped, saying why; everything else runs.
blender() {
  if [ ! -f .venv-bpy/.installed ] || [ requirements-bpy.lock -nt .venv-bpy/.installed ]; then
    echo "[test-setup] installing bpy (Blender as a Python module) into .venv-bpy"
    ${PY:-python3.11} -m venv .venv-bpy && .venv-bpy/bin/pip install -q -r requirements-bpy.lock \
      && touch .venv-bpy/.installed
  fi
}

declare -A pid
t0=$SECONDS
for job in debian viewer blender; do
  ( s=$SECONDS; "$job"; rc=$?; echo "[test-setup] $job: $((SECONDS - s)) s (exit $rc)"; exit $rc ) \
    >"$LOGS/setup-$job.log" 2>&1 &
  pid[$job]=$!
done
declare -A rc
for job in debian viewer blender; do
  wait "${pid[$job]}"
  rc[$job]=$?
  cat "$LOGS/setup-$job.log" >&2
done
echo "[test-setup] all three: $((SECONDS - t0)) s" >&2

if [ "${rc[debian]}" -ne 0 ]; then
  command -v chromium >/dev/null 2>&1 || echo "[test-setup] could not install chromium; browser tests will fail" >&2
  command -v ffmpeg >/dev/null 2>&1 || echo "[test-setup] could not install ffmpeg; the video tests will be skipped" >&2
fi
if [ "${rc[blender]}" -ne 0 ]; then
  echo "[test-setup] could not install bpy; the Blender import tests will be skipped" >&2
fi
if [ "${rc[viewer]}" -ne 0 ]; then
  echo "[test-setup] the viewer build failed (exit ${rc[viewer]}): see above" >&2
  exit "${rc[viewer]}"
fi
exit 0
