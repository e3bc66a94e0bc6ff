#!/usr/bin/env bash
# Real-browser checks of volbrick's HTML pages in Debian's headless chromium.
#
#   tests/browser/run.sh [VOLBRICK_BINARY]   (default: target/debug/volbrick, as cargo test builds it)
#
# Installs what is missing (chromium from Debian, playwright-core from npm into
# tests/browser/node_modules at the version package-lock.json pins), makes each page with the
# given binary (built if absent), opens it offline and checks
# it (tests/browser/check_page.mjs): no console or page error, every image decoded, and the
# page's own checks. Screenshots go to $BROWSER_OUT (default target/browser).
#
# To add a page: one `page NAME [--check CHECK] [--exit CODE] -- COMMAND...` line at the end;
# COMMAND writes "$out/NAME.html".
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
bin="${1:-$root/target/debug/volbrick}"
out="${BROWSER_OUT:-$root/target/browser}"
t_start=$(date +%s)

if [ ! -x "$bin" ]; then
  if [ -n "${1:-}" ]; then
    echo "browser tests: $bin is not an executable volbrick" >&2
    exit 1
  fi
  (cd "$root" && cargo build --locked --bin volbrick)
fi
if ! command -v chromium >/dev/null 2>&1; then
  echo "browser tests: installing chromium (Debian)" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q >/dev/null || { echo "browser tests: apt-get update failed" >&2; exit 1; }
  apt-get install -y -q --no-install-recommends chromium >/dev/null \
    || { echo "browser tests: apt-get install chromium failed" >&2; exit 1; }
fi
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  echo "browser tests: node and npm are needed (apt-get install nodejs npm)" >&2
  exit 1
fi
want=$(node -e 'console.log(require(process.argv[1]).packages["node_modules/playwright-core"].version)' "$here/package-lock.json")
have=$(node -e 'try{console.log(require(process.argv[1]).version)}catch(e){console.log("none")}' "$here/node_modules/playwright-core/package.json")
if [ "$want" != "$have" ]; then
  echo "browser tests: installing playwright-core (npm ci)" >&2
  (cd "$here" && npm ci --no-audit --no-fund --loglevel=error) \
    || { echo "browser tests: npm ci in tests/browser failed" >&2; exit 1; }
fi
if ! chromium --headless --no-sandbox --disable-gpu --dump-dom about:blank >/dev/null 2>&1; then
  echo "browser tests: chromium is installed but cannot start headless (chromium --headless --dump-dom about:blank failed)" >&2
  exit 1
fi

rm -rf "$out"
mkdir -p "$out"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
passed=0
failed=0

# page NAME [--check CHECK]... [--exit CODE] -- COMMAND...: runs COMMAND, which must exit with
# CODE (default 0) and write "$out/NAME.html", then checks the page with the generic checks and
# each named CHECK of check_page.mjs.
page() {
  local name="$1"
  shift
  local checks=()
  local want=0
  while [ "$1" != "--" ]; do
    case "$1" in
      --check) checks+=("--check" "$2"); shift 2 ;;
      --exit) want="$2"; shift 2 ;;
      *) echo "browser tests: page $name: unknown option $1" >&2; exit 2 ;;
    esac
  done
  shift
  local t0 got=0
  t0=$(date +%s%N)
  "$@" || got=$?
  if [ "$got" != "$want" ] || [ ! -f "$out/$name.html" ]; then
    echo "FAIL $name: making the page exited $got (expected $want) or wrote no $out/$name.html: $*" >&2
    failed=$((failed + 1))
    return
  fi
  echo "$name: made in $((($(date +%s%N) - t0) / 1000000)) ms, $(stat -c %s "$out/$name.html") bytes"
  if node "$here/check_page.mjs" "$out/$name.html" "$out/$name.png" "${checks[@]}"; then
    passed=$((passed + 1))
  else
    rc=$?
    if [ "$rc" = 3 ]; then
      echo "browser tests: chromium could not start (see above)" >&2
      exit 1
    fi
    failed=$((failed + 1))
  fi
}

# The inputs: the shipped sample, converted.
"$bin" convert "$root/fixtures/sample/ct_phantom.nrrd" -o "$work/ct.vbk" --brick-size 16 --no-fsync -q

page inspect --check inspect-slider -- "$bin" inspect "$work/ct.vbk" --html "$out/inspect.html"

# The regression report of the project's own suite (tests/regress): passing, and with the
# one-ULP compositing test hook, where every exact case fails with golden, new and diff.
page regress --check regress-report -- "$bin" regress "$root/tests/regress/suite.toml" \
  --out "$work/regress-out" --html "$out/regress.html" --quiet
page regress-failing --check regress-report --exit 1 -- env VOLBRICK_TEST_COMPOSITE_ULP=1 \
  "$bin" regress "$root/tests/regress/suite.toml" --out "$work/regress-failing-out" \
  --html "$out/regress-failing.html" --quiet

echo "browser tests: $passed passed, $failed failed ($(($(date +%s) - t_start)) s)"
[ "$failed" = 0 ]
