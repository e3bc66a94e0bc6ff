#!/usr/bin/env bash
# Runs every fuzz target of tests/fuzz one after the other (libFuzzer through cargo-fuzz, nightly
# toolchain), each for SECONDS (default 600), with seed corpora copied from fixtures/ at run time
# into $CORPUS (default /tmp/volbrick-fuzz-corpus; nothing is committed). Logs go to $LOGS
# (default /tmp/volbrick-fuzz-logs), each line prefixed with the seconds since the target started;
# the last lines give executions and coverage (cov/ft), and the summary printed per target shows
# the coverage at half time beside the final one (a plateau when they are close). A crash input
# lands in tests/fuzz/artifacts/TARGET/. After each run the corpus is replayed with a 32 MB limit
# on any single allocation ($MALLOC_MB; 1100 MB for tiff_file, see below), which reports inputs that allocate for a size they only
# claim (the 2048 MB limit of the run does not). Container seeds are written by $VOLBRICK (default
# target/release/volbrick, built when missing). scene_file gets a dictionary of the scene's keys
# and values and one seed per field and kind of value (tests/fuzz/scene_inputs.py, needs python3),
# so that it reaches the fields' types instead of spending its time spelling key names.
#
#   bench/fuzz_all.sh [SECONDS] [TARGET...]
#
# Needs: rustup's nightly toolchain and `cargo install --locked cargo-fuzz`.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-600}
shift || true
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=(nrrd_header metaimage_header nifti_header dicom_file tiff_file container scene_file compare_image)
fi
corpus=${CORPUS:-/tmp/volbrick-fuzz-corpus}
logs=${LOGS:-/tmp/volbrick-fuzz-logs}
command -v cargo-fuzz >/dev/null || { echo "cargo-fuzz missing: cargo install --locked cargo-fuzz" >&2; exit 1; }
rustup run nightly rustc --version >/dev/null || { echo "the nightly toolchain is missing: rustup toolchain install nightly" >&2; exit 1; }
mkdir -p "$logs"

seed() { # seed TARGET FILES...
  local t=$1; shift
  mkdir -p "$corpus/$t"
  for f in "$@"; do [ -f "$f" ] && cp -f "$f" "$corpus/$t/$(echo "$f" | tr '/' '_')"; done
}
seed nrrd_header fixtures/nrrd/*.nrrd fixtures/sample/*.nrrd fixtures/bad/*.nrrd
seed metaimage_header fixtures/metaimage/*.mha fixtures/bad/*.mha
seed nifti_header fixtures/nifti/*.nii fixtures/nifti/*.nii.gz fixtures/bad/*.nii
seed dicom_file $(find fixtures/dicom -type f -size -200k ! -name '*.py' ! -name '*.json' | head -200) fixtures/bad/*.dcm
seed tiff_file fixtures/tiff/*.tif fixtures/bad/*.tif
seed scene_file $(find fixtures docs examples -name '*.json' -size -64k -o -name '*.toml' -size -64k | head -100)
seed compare_image fixtures/compare/*.png fixtures/compare/*.exr
if [[ " ${targets[*]} " == *" scene_file "* ]]; then
  tests/fuzz/scene_inputs.py dict >"$corpus/scene.dict"
  tests/fuzz/scene_inputs.py seeds "$corpus/scene_file"
fi
# containers: written by $VOLBRICK from small fixtures (several codecs), when that target runs
if [[ " ${targets[*]} " == *" container "* ]]; then
  mkdir -p "$corpus/container"
  vb=${VOLBRICK:-target/release/volbrick}
  if [ ! -x "$vb" ]; then cargo build --release --locked; vb=target/release/volbrick; fi
  for codec in none zstd:3; do
    for f in fixtures/nrrd/pynrrd_gzip_i16.nrrd fixtures/metaimage/sitk_u16.mha; do
      out="$corpus/container/$(basename "$f").${codec/:/}.vbk"
      [ -f "$out" ] || "$vb" convert "$f" -o "$out" --brick-size 16 --codec "$codec" -q --no-fsync
    done
  done
fi

stamp() { # prefixes each line with the seconds since the target started
  local t0=$SECONDS l
  while IFS= read -r l; do printf '%ss %s\n' "$((SECONDS - t0))" "$l"; done
}

for t in "${targets[@]}"; do
  echo "== $t: ${secs}s" >&2
  extra=()
  [ "$t" = scene_file ] && extra=(-dict="$(realpath "$corpus/scene.dict")")
  nice -n 19 cargo +nightly fuzz build --fuzz-dir tests/fuzz -O "$t" # before the clock starts
  nice -n 19 cargo +nightly fuzz run --fuzz-dir tests/fuzz -O "$t" "$corpus/$t" -- \
    -max_total_time="$secs" -rss_limit_mb=2048 -max_len=1048576 -print_final_stats=1 "${extra[@]}" 2>&1 |
    stamp >"$logs/$t.log" || echo "$t: libFuzzer exited with an error (see $logs/$t.log)" >&2
  # coverage at half time and at the end: a plateau when they are close
  awk -v h=$((secs / 2)) '/#[0-9]+.*cov:/ { if ($1 + 0 <= h) half = $0; last = $0 }
    END { print "  at " h "s: " half; print "  at end: " last }' "$logs/$t.log" >&2
  grep -E 'stat::number_of_executed_units|stat::peak_rss' "$logs/$t.log" >&2 || true
  # Amplification check: the corpus replayed with a limit of $MALLOC_MB (default 32) MB on any one
  # allocation, far below the run's 2048 MB, so a small input that makes a parser allocate for a
  # size it only claims is reported (out-of-memory artifact in tests/fuzz/artifacts/TARGET/).
  # The tiff crate reserves a tag's value array for its declared count (bounded by the decoder's
  # 1 GiB limit) and fills it as values are read, so its reservation is not resident memory.
  mb=${MALLOC_MB:-32}
  [ "$t" = tiff_file ] && mb=${MALLOC_MB:-1100}
  nice -n 19 cargo +nightly fuzz run --fuzz-dir tests/fuzz -O "$t" "$corpus/$t" -- \
    -runs=0 -malloc_limit_mb="$mb" -rss_limit_mb=4096 -max_len=1048576 \
    >"$logs/$t.malloc.log" 2>&1 &&
    echo "  no input allocates more than $mb MB at once" >&2 ||
    echo "$t: an input allocates more than $mb MB at once (see $logs/$t.malloc.log)" >&2
done
