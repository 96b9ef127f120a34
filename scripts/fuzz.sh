#!/usr/bin/env bash
# Fuzzes cubecorr's mesh readers and validation with cargo-fuzz (libFuzzer), one target at a time.
#
#   scripts/fuzz.sh                 # every target, FUZZ_SECONDS each (default 60)
#   scripts/fuzz.sh read_ply validate
#   FUZZ_SECONDS=600 FUZZ_FLAGS=-a scripts/fuzz.sh   # longer, with debug assertions / overflow checks
#
# Needs the nightly toolchain (rustup toolchain install nightly) and cargo-fuzz (installed here from crates.io
# when missing). Seeds come from the robustness corpus (tests/robustness.rs, write_fuzz_seeds) and the
# corpus grows under fuzz/corpus/<target>/ (git-ignored); crashes land in fuzz/artifacts/<target>/. Per-target
# figures (time, executions, corpus size) are appended to fuzz/logs/summary.tsv. Exit status: 1 when any
# target found a crash, else 0.
set -euo pipefail
cd "$(dirname "$0")/.."

FUZZ_SECONDS="${FUZZ_SECONDS:-60}"
FUZZ_FLAGS="${FUZZ_FLAGS:-}"
FUZZ_MAX_LEN="${FUZZ_MAX_LEN:-65536}"

if ! rustup toolchain list | grep -q '^nightly'; then
    echo "fuzz.sh: the nightly toolchain is needed: rustup toolchain install nightly" >&2
    exit 2
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    echo "fuzz.sh: installing cargo-fuzz from crates.io" >&2
    cargo install cargo-fuzz
fi

if [ ! -d fuzz/corpus/read_obj ] || [ "${FUZZ_RESEED:-0}" = 1 ]; then
    echo "fuzz.sh: writing seeds from the robustness corpus" >&2
    CUBECORR_FUZZ_SEED_DIR="$PWD/fuzz/corpus" cargo test -q --test robustness write_fuzz_seeds -- --ignored --exact >&2
fi

if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi

# Build every target once, then run the libFuzzer binaries directly: `cargo fuzz run` would re-check (and,
# while the crate is being edited, rebuild) before each target.
# shellcheck disable=SC2086
cargo +nightly fuzz build -O $FUZZ_FLAGS >&2
bin_dir="fuzz/target/$(rustc -vV | sed -n 's/^host: //p')/release"
mkdir -p fuzz/logs
[ -f fuzz/logs/summary.tsv ] || printf 'date\ttarget\tseconds\texecutions\tcorpus_files\tcorpus_bytes\tcoverage\tresult\n' > fuzz/logs/summary.tsv
status=0
for t in "${targets[@]}"; do
    mkdir -p "fuzz/corpus/$t"
    log="fuzz/logs/$t.log"
    echo "fuzz.sh: $t for ${FUZZ_SECONDS}s" >&2
    result=ok
    mkdir -p "fuzz/artifacts/$t"
    if ! "$bin_dir/$t" "fuzz/corpus/$t" -artifact_prefix="fuzz/artifacts/$t/" \
        -max_total_time="$FUZZ_SECONDS" -max_len="$FUZZ_MAX_LEN" -timeout=10 -rss_limit_mb=2048 \
        -print_final_stats=1 >"$log" 2>&1; then
        result=CRASH
        status=1
    fi
    execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || true)
    cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || true)
    files=$(find "fuzz/corpus/$t" -type f | wc -l)
    bytes=$(du -sb "fuzz/corpus/$t" | cut -f1)
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$(date -u +%FT%TZ)" "$t" "$FUZZ_SECONDS" "${execs:-?}" "$files" "$bytes" "${cov:-?}" "$result" \
        | tee -a fuzz/logs/summary.tsv
    if [ "$result" = CRASH ]; then
        grep -m5 -E 'panicked|ERROR|SUMMARY|artifact' "$log" >&2 || true
    fi
done
exit $status
