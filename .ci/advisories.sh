#!/usr/bin/env bash
# `cargo deny check advisories`, against the live RustSec database when it can be fetched, and
# otherwise against the snapshot in .ci/advisory-db (refreshed by .ci/refresh_advisories.py),
# saying which one and how old. Fails when a dependency has advisories in the full database but
# the snapshot does not cover it (a new dependency since the last refresh).
set -euo pipefail
cd "$(dirname "$0")/.."
if cargo deny --locked --config .ci/deny.toml fetch db >/dev/null 2>&1; then
  echo "advisories: live RustSec database"
  exec cargo deny --locked --config .ci/deny.toml check advisories
fi
# --offline below needs every crate of Cargo.lock downloaded
cargo fetch --locked >/dev/null
snap=.ci/advisory-db
date=$(sed -n 's/^date //p' "$snap/SNAPSHOT")
commit=$(sed -n 's/^commit //p' "$snap/SNAPSHOT")
echo "WARNING: the live RustSec database (github.com/RustSec/advisory-db) cannot be fetched;" \
  "checking against the committed snapshot of $date (commit $commit): advisories published" \
  "since then are not seen" >&2
missing=$(sed -n 's/^name = "\(.*\)"$/\1/p' Cargo.lock | sort -u | comm -12 - <(sort -u "$snap/INDEX") \
  | while read -r name; do [ -d "$snap/crates/$name" ] || echo "$name"; done)
if [ -n "$missing" ]; then
  echo "the advisory snapshot does not cover these dependencies, which have advisories:" $missing \
    "— run .ci/refresh_advisories.py on a checkout of the database" >&2
  exit 1
fi
# cargo-deny reads a database from a git repository, in a folder named after the database's
# URL (`advisory-db-3157b0e258782691` for the default one) under `db-path`: make one from the
# snapshot, dated as the snapshot (so cargo-deny sees its real age), outside the source tree.
work=target/advisory-db-snapshot
db="$work/dbs/advisory-db-3157b0e258782691"
rm -rf "$work" && mkdir -p "$db"
cp -r "$snap/crates" "$db/"
export GIT_AUTHOR_DATE="$date" GIT_COMMITTER_DATE="$date"
git -C "$db" init -q -b main
git -C "$db" -c user.name=snapshot -c user.email=snapshot@localhost add -A
git -C "$db" -c user.name=snapshot -c user.email=snapshot@localhost commit -q -m "RustSec snapshot $commit"
# the same policy, pointed at the snapshot
sed -e "s|^\[advisories\]|[advisories]\ndb-path = \"$(cd "$work/dbs" && pwd)\"|" .ci/deny.toml > "$work/deny.toml"
exec cargo deny --offline --locked --config "$work/deny.toml" check advisories
