#!/usr/bin/env bash
# Installs everything a fresh Debian machine needs to build, run and test cubecorr. Idempotent: each step is
# skipped when its tool is already present at the right version.
#   - Debian packages: chromium + chromium-driver (headless browser tests), mesa-vulkan-drivers + libvulkan1
#     (lavapipe: a CPU Vulkan driver for the native GPU tests)
#   - the wasm32-unknown-unknown Rust target
#   - wasm-bindgen-cli at exactly the version of the wasm-bindgen crate in Cargo.lock
#   - npm packages from package-lock.json
set -euo pipefail
cd "$(dirname "$0")/.."

log() { printf '[setup] %s\n' "$*" >&2; }

SUDO=""
if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

missing=()
[ -x /usr/bin/chromium ] || missing+=(chromium)
[ -x /usr/bin/chromedriver ] || missing+=(chromium-driver)
dpkg -s mesa-vulkan-drivers >/dev/null 2>&1 || missing+=(mesa-vulkan-drivers)
dpkg -s libvulkan1 >/dev/null 2>&1 || missing+=(libvulkan1)
if [ ${#missing[@]} -gt 0 ]; then
  log "installing Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
  log "adding the wasm32-unknown-unknown target"
  rustup target add wasm32-unknown-unknown
fi

want=$(awk '/^name = "wasm-bindgen"$/{getline; gsub(/version = |"/,""); print; exit}' Cargo.lock)
have=$(wasm-bindgen --version 2>/dev/null | awk '{print $2}' || true)
if [ -n "$want" ] && [ "$want" != "$have" ]; then
  # without the default TLS feature (rustls, ring, webpki: 24 of its 210 crates): the test runner talks to
  # a local chromedriver over plain http and nothing here downloads
  log "installing wasm-bindgen-cli $want (found '${have:-none}'; takes 5-10 minutes)"
  cargo install wasm-bindgen-cli --version "$want" --no-default-features
fi

if [ -f package-lock.json ]; then
  if [ ! -d node_modules ] || [ package-lock.json -nt node_modules/.package-lock.json ]; then
    log "installing npm packages"
    npm ci --no-audit --no-fund --loglevel=error
  fi
fi
log "ready"
