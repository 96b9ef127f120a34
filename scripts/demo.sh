#!/usr/bin/env bash
# The main job on the built-in sample meshes: installs what is missing, matches the sample pair with the CLI
# (writing out/demo/), evaluates it against its known ground truth (identity: same connectivity), then builds
# and serves the browser demo, which opens with the same pair loaded and matched.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

echo "== CLI: building (release) =="
cargo build --release --bin cubecorr
bin=target/release/cubecorr
src=sample:creature-walk
tgt=sample:creature-sit
echo "== CLI: cubecorr info $src =="
"$bin" info "$src"
echo "== CLI: cubecorr match $src $tgt -o out/demo =="
"$bin" match "$src" "$tgt" -o out/demo
echo "== CLI: cubecorr eval $src $tgt out/demo --gt identity =="
"$bin" eval "$src" "$tgt" out/demo --gt identity

echo "== browser demo =="
npm run --silent start:web
