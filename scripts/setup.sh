#!/usr/bin/env bash
# Idempotent set-up: apt packages, a virtual environment, the package and its deps.
# The venv lives outside the checkout (INTPHYS_VENV, default ~/.venvs/intphys) so fresh
# clones on the same machine reuse it; deps are reinstalled only when pyproject.toml changes.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${INTPHYS_VENV:-$HOME/.venvs/intphys}

missing=()
for pkg in libusb-1.0-0 libgomp1; do
  dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  echo "[setup] apt-get install ${missing[*]}"
  $SUDO apt-get update -q >/dev/null
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q "${missing[@]}" >/dev/null
fi

[ -x "$VENV/bin/python" ] || { echo "[setup] creating $VENV"; python3 -m venv "$VENV"; }
stamp="$VENV/.intphys-deps"
want=$(sha256sum pyproject.toml | cut -c1-16)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "[setup] installing dependencies into $VENV (first time: ~15 min, several GB)"
  "$VENV/bin/pip" install -q --upgrade pip
  "$VENV/bin/pip" install -q -e ".[dev]"
  echo "$want" > "$stamp"
fi
# Point the editable install at this checkout (cheap; no dependency resolution).
"$VENV/bin/pip" install -q --no-deps --no-build-isolation -e . >/dev/null
echo "[setup] ready: $VENV"
