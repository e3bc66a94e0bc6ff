#!/usr/bin/env python3
"""Refresh .ci/advisory-db, the RustSec snapshot .ci/run checks against when the live database
(github.com/RustSec/advisory-db) cannot be fetched.

Usage: .ci/refresh_advisories.py ADVISORY_DB_CHECKOUT [COMMIT DATE]

Keeps, for every package named in the workspace's Cargo.lock, each advisory's TOML front matter
and its title line (the facts cargo-deny matches on: id, package, affected and patched versions),
and writes INDEX (every package the full database has advisories for, so that .ci/run notices a
new dependency the snapshot does not cover) and SNAPSHOT (where and when it was taken).
The database is public domain (CC0-1.0) except advisories imported from GHSA (CC-BY-4.0, each
with its `license` and `url` fields kept for attribution).
"""
import os
import re
import shutil
import sys

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
src = sys.argv[1]
out = os.path.join(root, ".ci", "advisory-db")
lock = open(os.path.join(root, "Cargo.lock")).read()
ours = set(re.findall(r'^name = "([^"]+)"', lock, re.M))
crates_dir = os.path.join(src, "crates")
every = sorted(os.listdir(crates_dir))
if os.path.isdir(out):
    shutil.rmtree(out)
os.makedirs(os.path.join(out, "crates"))
kept = 0
for name in every:
    if name not in ours:
        continue
    os.makedirs(os.path.join(out, "crates", name))
    for f in sorted(os.listdir(os.path.join(crates_dir, name))):
        text = open(os.path.join(crates_dir, name, f)).read()
        m = re.match(r"(```toml\n.*?\n```\n)\s*(# [^\n]*)\n", text, re.S)
        if not m:
            sys.exit(f"{name}/{f}: no TOML front matter and title")
        with open(os.path.join(out, "crates", name, f), "w") as w:
            w.write(m.group(1) + "\n" + m.group(2) + "\n")
        kept += 1
with open(os.path.join(out, "INDEX"), "w") as w:
    w.write("\n".join(every) + "\n")
commit = sys.argv[2] if len(sys.argv) > 2 else "unknown"
date = sys.argv[3] if len(sys.argv) > 3 else "unknown"
with open(os.path.join(out, "SNAPSHOT"), "w") as w:
    w.write(f"source github.com/RustSec/advisory-db\ncommit {commit}\ndate {date}\n")
print(f"{kept} advisories for {len(os.listdir(os.path.join(out, 'crates')))} of our packages; "
      f"{len(every)} packages in the full database")
