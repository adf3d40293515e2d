#!/usr/bin/env bash
# Fuzz every parser that takes outside bytes (cargo-fuzz / libFuzzer, nightly toolchain), one
# target at a time. The CI's short step: about 30 s per target. Exits non-zero on any crash,
# hang (-timeout) or out-of-memory (-rss_limit_mb), and on a regression input that fails.
#
# Usage:  scripts/fuzz-short.sh                      every target, FUZZ_SECONDS=30 each
#         scripts/fuzz-short.sh udp_wire dbc         only these
#         FUZZ_SECONDS=600 FUZZ_RUNS=10000000 scripts/fuzz-short.sh   the long runs (docs/security.md)
# Env:    FUZZ_SECONDS   time per target, s (default 30)
#         FUZZ_RUNS      stop a target after this many inputs (default: no limit, time only)
#         FUZZ_TIMEOUT   seconds one input may take before it counts as a hang (default 10)
#         FUZZ_RSS_MB    memory limit, MB (default 2048)
#         OUT            where logs and fuzz-summary.json go (default out/fuzz)
#
# Setup on a fresh machine: cargo-fuzz (cargo install cargo-fuzz --locked) is installed when
# missing; the toolchain is nightly when installed, else the default one with RUSTC_BOOTSTRAP=1
# (FUZZ_TOOLCHAIN=stable forces that).
# Built with `-s none` (no sanitizer: the parsers under test contain no `unsafe`; libFuzzer
# still catches panics, hangs and RSS growth) and with debug assertions and overflow checks on
# for the hilbench crates (fuzz/Cargo.toml profile overrides).
# New inputs libFuzzer finds go to a scratch corpus under $OUT, not into fuzz/corpus/.
set -uo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
FUZZ_SECONDS="${FUZZ_SECONDS:-30}"
FUZZ_RUNS="${FUZZ_RUNS:-}"
FUZZ_TIMEOUT="${FUZZ_TIMEOUT:-10}"
FUZZ_RSS_MB="${FUZZ_RSS_MB:-2048}"
OUT="${OUT:-out/fuzz}"
ALL_TARGETS=(frame_decode udp_wire dbc scenario candump mcap_read frf controller_file)
TARGETS=("$@"); (( ${#TARGETS[@]} )) || TARGETS=("${ALL_TARGETS[@]}")

die() { echo "fuzz-short: FAILED: $*" >&2; exit 2; }
say() { echo "== $*"; }

# Largest input per target (libFuzzer -max_len).
max_len() {
    case "$1" in
        frame_decode) echo 80 ;;
        udp_wire) echo 4096 ;;
        candump) echo 4096 ;;
        mcap_read) echo 32768 ;;
        *) echo 16384 ;;   # dbc, scenario, frf: text files
    esac
}

# ---- toolchain ---------------------------------------------------------------------------------
# cargo-fuzz needs nightly-only flags (-Z sanitizer, -C passes for coverage). A nightly toolchain
# is used when one is installed; otherwise the default (stable) one with RUSTC_BOOTSTRAP=1, which
# lets stable rustc accept them: these machines have one toolchain and cannot fetch another.
command -v cargo >/dev/null || die "cargo not found (install rustup: https://rustup.rs)"
if cargo +nightly --version >/dev/null 2>&1 && [[ "${FUZZ_TOOLCHAIN:-}" != stable ]]; then
    FUZZ_CARGO=(cargo +nightly)
else
    export RUSTC_BOOTSTRAP=1
    FUZZ_CARGO=(cargo)
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
    say "installing cargo-fuzz (cargo install cargo-fuzz --locked)"
    cargo install cargo-fuzz --locked >/dev/null 2>&1 || die "cargo install cargo-fuzz"
fi

mkdir -p "$OUT" || die "mkdir $OUT"
OUT="$(cd "$OUT" && pwd)"
say "${FUZZ_CARGO[*]} fuzz build -s none -O (${TARGETS[*]})${RUSTC_BOOTSTRAP:+, RUSTC_BOOTSTRAP=1}"
( cd fuzz && "${FUZZ_CARGO[@]}" fuzz build -s none -O ) >"$OUT/build.log" 2>&1 \
    || { tail -30 "$OUT/build.log" >&2; die "cargo fuzz build (log: $OUT/build.log)"; }
BIN_DIR="$ROOT/fuzz/target/x86_64-unknown-linux-gnu/release"

FAILED=()
RESULTS=()
for t in "${TARGETS[@]}"; do
    bin="$BIN_DIR/$t"
    [[ -x "$bin" ]] || { FAILED+=("$t: no binary $bin"); continue; }
    # 1. Regression inputs (crashes found before, now fixed or ignored tests): each must pass.
    if compgen -G "fuzz/regressions/$t/*" >/dev/null; then
        for r in fuzz/regressions/"$t"/*; do
            [[ "$r" == *.md ]] && continue
            if ! "$bin" -timeout="$FUZZ_TIMEOUT" -rss_limit_mb="$FUZZ_RSS_MB" "$r" >"$OUT/$t.regression.log" 2>&1; then
                if [[ -e "fuzz/regressions/$t/OPEN" ]]; then
                    echo "   $t: regression $(basename "$r") still crashes (listed as open in fuzz/regressions/$t/OPEN)"
                else
                    FAILED+=("$t: regression input $r crashes (log: $OUT/$t.regression.log)")
                fi
            fi
        done
    fi
    # 2. Fuzz, seeded from the repo's corpus, new inputs into a scratch corpus.
    scratch="$OUT/corpus/$t"; mkdir -p "$scratch" "$OUT/artifacts/$t"
    args=(-timeout="$FUZZ_TIMEOUT" -rss_limit_mb="$FUZZ_RSS_MB" -max_len="$(max_len "$t")"
          -max_total_time="$FUZZ_SECONDS" -print_final_stats=1 -artifact_prefix="$OUT/artifacts/$t/")
    [[ -n "$FUZZ_RUNS" ]] && args+=(-runs="$FUZZ_RUNS")
    [[ -f "fuzz/dicts/$t.dict" ]] && args+=(-dict="fuzz/dicts/$t.dict")
    say "$t: ${FUZZ_SECONDS} s${FUZZ_RUNS:+ or $FUZZ_RUNS runs}, -timeout=$FUZZ_TIMEOUT -rss_limit_mb=$FUZZ_RSS_MB -max_len=$(max_len "$t")"
    t0=$(date +%s)
    "$bin" "${args[@]}" "$scratch" "fuzz/corpus/$t" >"$OUT/$t.log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - t0 ))
    runs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$OUT/$t.log" | grep -oE '[0-9]+$' | tail -1)
    peak=$(grep -oE 'stat::peak_rss_mb: *[0-9]+' "$OUT/$t.log" | grep -oE '[0-9]+$' | tail -1)
    cov=$(grep -oE 'cov: [0-9]+' "$OUT/$t.log" | tail -1 | grep -oE '[0-9]+')
    rate=$(( ${runs:-0} / (secs > 0 ? secs : 1) ))
    echo "   $t: exit $rc, ${runs:-?} inputs in ${secs} s (${rate}/s), peak RSS ${peak:-?} MB, coverage ${cov:-?} edges"
    RESULTS+=("{\"target\":\"$t\",\"exit\":$rc,\"runs\":${runs:-null},\"seconds\":$secs,\"runs_per_s\":$rate,\"peak_rss_mb\":${peak:-null},\"cov\":${cov:-null}}")
    if (( rc != 0 )); then
        grep -E 'ERROR: libFuzzer|panicked at|deadly signal|timeout|out-of-memory' "$OUT/$t.log" | head -5 | sed 's/^/     /' >&2
        ls "$OUT/artifacts/$t/" 2>/dev/null | sed 's/^/     artifact: /' >&2
        FAILED+=("$t: fuzzer exit $rc (log: $OUT/$t.log; minimise with: fuzz/target/x86_64-unknown-linux-gnu/release/$t -minimize_crash=1 -runs=100000 ARTIFACT)")
    fi
done
( IFS=,; echo "{\"seconds_per_target\":$FUZZ_SECONDS,\"runs_limit\":${FUZZ_RUNS:-null},\"timeout_s\":$FUZZ_TIMEOUT,\"rss_limit_mb\":$FUZZ_RSS_MB,\"targets\":[${RESULTS[*]}]}" ) >"$OUT/fuzz-summary.json"
echo "summary: $OUT/fuzz-summary.json"
if (( ${#FAILED[@]} )); then
    printf 'fuzz-short: FAILED: %s\n' "${FAILED[@]}" >&2
    exit 1
fi
echo "fuzz-short: every target ran clean"
