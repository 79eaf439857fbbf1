#!/usr/bin/env bash
# Runs every fuzz target for SECONDS each (default 120), one after another, from the committed
# seeds (fuzz/seeds/) plus seeds made here from a real store and real SEG-Y files; prints each
# target's executions, coverage and peak RSS. Usage: fuzz/campaign.sh [SECONDS] [TARGET...]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-120}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(parse_headers specs tf store shard sidecar segy_ingest serve)
export RUSTC_BOOTSTRAP=1
cargo fuzz build >/dev/null
bin=target/release/seisocc
cargo build --release --offline --quiet
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# Seeds from a store like the targets' template (same shape, so the same files in the same order).
"$bin" synth channel --dims 40,36,40 --format ieee -o "$work/c.sgy" 2>/dev/null
"$bin" ingest "$work/c.sgy" -o "$work/c.zarr" --brick 16 2>/dev/null
"$bin" occlusion "$work/c.zarr" --radius 2 2>/dev/null
"$bin" synth spheres --dims 8,8,16 -o "$work/small.sgy" 2>/dev/null
for t in "${targets[@]}"; do mkdir -p "fuzz/corpus/$t"; done
if [ -d fuzz/corpus/store ]; then
  i=0
  while read -r f; do
    { printf "\\x$(printf %02x $i)"; cat "$f"; } > "fuzz/corpus/store/seed-$i"
    i=$((i + 1))
  done < <(find "$work/c.zarr" -name zarr.json | sort)
fi
if [ -d fuzz/corpus/shard ]; then
  for s in $(seq 0 40); do
    for m in 1 2 3; do
      printf "\\x$(printf %02x $s)\\x$(printf %02x $m)\\x10\\x00\\x01\\x20\\x00\\xff" > "fuzz/corpus/shard/seed-$s-$m"
    done
  done
fi
if [ -d fuzz/corpus/segy_ingest ]; then
  cp "$work/small.sgy" fuzz/corpus/segy_ingest/synth-small
  find ../shared/data/segy -type f -size -65536c ! -name '*.npy' ! -name '*.md' ! -name '*.txt' |
    while read -r f; do cp "$f" "fuzz/corpus/segy_ingest/$(basename "$(dirname "$f")")__$(basename "$f")"; done
  [ -d fuzz/corpus/parse_headers ] && cp fuzz/corpus/segy_ingest/* fuzz/corpus/parse_headers/
fi
for t in specs tf sidecar serve; do
  [ -d "fuzz/corpus/$t" ] && cp fuzz/seeds/$t/* "fuzz/corpus/$t/"
done

echo "| target | seconds | executions | exec/s | coverage (cov) | features (ft) | corpus | peak RSS (MB) | result |"
echo "|---|---|---|---|---|---|---|---|---|"
for t in "${targets[@]}"; do
  log="$work/$t.log"
  set +e
  # The server keeps its caches (decoded bricks, shards) from one request to the next, by
  # design, and a GPU render loads the Vulkan loader, which leaks at exit: LeakSanitizer would
  # report both.
  extra=()
  asan=${ASAN_OPTIONS:-}
  [ "$t" = serve ] && extra=(-detect_leaks=0) && asan=detect_leaks=0
  ASAN_OPTIONS=$asan cargo fuzz run "$t" "fuzz/corpus/$t" -- -max_total_time="$seconds" -rss_limit_mb=2048 \
    -malloc_limit_mb=512 -max_len=65536 -timeout=20 -print_final_stats=1 "${extra[@]}" >"$log" 2>&1
  rc=$?
  set -e
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || echo 0)
  rss=$(grep -o 'stat::peak_rss_mb: *[0-9]*' "$log" | grep -o '[0-9]*$' | tail -1 || echo ?)
  last=$(grep -E '^#[0-9]+' "$log" | tail -1)
  cov=$(echo "$last" | grep -o 'cov: [0-9]*' | grep -o '[0-9]*' || echo ?)
  ft=$(echo "$last" | grep -o 'ft: [0-9]*' | grep -o '[0-9]*' || echo ?)
  corp=$(echo "$last" | grep -o 'corp: [0-9]*' | grep -o '[0-9]*' || echo ?)
  result=$([ $rc -eq 0 ] && echo "no crash" || echo "FAILED (rc $rc): see fuzz/artifacts/$t")
  echo "| $t | $seconds | $execs | $((execs / seconds)) | $cov | $ft | $corp | $rss | $result |"
  [ $rc -eq 0 ] || tail -40 "$log" >&2
done
