#!/usr/bin/env bash
# Create .venv at the repository root with the pinned dependencies and the package, editable.
# Idempotent: when nothing it depends on changed since the last run, it returns at once.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-python3}"
stamp_src=$(cat requirements.txt requirements-dev.txt setup.py setup.cfg package.xml scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ -x .venv/bin/python ] && [ "$(cat .venv/.ked_twin_stamp 2>/dev/null)" = "$stamp_src" ]; then
  exit 0
fi
echo "[setup] creating .venv with pinned dependencies (one time)" >&2
[ -x .venv/bin/python ] || "$PY" -m venv .venv
pip_quiet() {  # pip's own warnings about this machine's mirror locations are noise
  .venv/bin/python -m pip install --quiet --disable-pip-version-check "$@" 2> >(grep -v "^WARNING: Location" >&2)
}
pip_quiet -r requirements-dev.txt
pip_quiet --no-deps --no-build-isolation -e .
# setup.cfg puts executables in lib/ked_twin (where `ros2 run` looks); the README promises them
# in .venv/bin too
for exe in .venv/lib/ked_twin/*; do
  [ -e "$exe" ] && ln -sf "../lib/ked_twin/$(basename "$exe")" ".venv/bin/$(basename "$exe")"
done
# test/test_fleet.py screenshots the fleet page in a real browser: Debian's chromium, when this
# runs as root with apt-get (else, or with KED_TWIN_NO_BROWSER=1, that one test skips, saying so)
if [ -z "${KED_TWIN_NO_BROWSER:-}" ] && ! command -v chromium >/dev/null 2>&1 \
   && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "[setup] installing chromium (the fleet page's screenshot test)" >&2
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; } \
    >/dev/null 2>&1 || echo "[setup] chromium not installed: test_fleet's screenshot test will skip" >&2
fi
# compile the numba kernels once, into their on-disk cache
.venv/bin/python -c "import ked_twin.model.integrate as i, ked_twin.model.machine as m; i.steady_state(m.nominal(), 160.0, max_newton=0)" >&2
echo "$stamp_src" > .venv/.ked_twin_stamp
echo "[setup] .venv ready" >&2
