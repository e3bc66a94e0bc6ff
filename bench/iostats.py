"""Summarises `strace -f -e trace=pread64,pwrite64,read,write` output: bytes moved by requests
of exactly 16 MiB at 16 MiB-aligned offsets (or shorter last requests) versus all bulk bytes."""
import re
import sys

M = 16 << 20
# Complete calls, and calls strace split across threads ("<unfinished ...>"): the request size
# and offset are on the first line either way; split calls count their requested size.
rx = re.compile(r"(pread64|pwrite64)\((\d+), .*?, (\d+), (\d+)(?:\)\s+=\s+(\d+)| <unfinished)")
# A pread's buffer is printed when it returns, so a split pread shows its size and offset only on
# the "<... pread64 resumed>" line.
rx_resumed = re.compile(r"<\.\.\. (pread64) resumed>.*?, (\d+), (\d+)\)\s+=\s+(\d+)")
tot = {"pread64": 0, "pwrite64": 0}
ali = {"pread64": 0, "pwrite64": 0}
n = {"pread64": 0, "pwrite64": 0}
for line in open(sys.argv[1]):
    r = rx_resumed.search(line)
    if r:
        call, size, off, got = r.group(1), int(r.group(2)), int(r.group(3)), int(r.group(4))
    else:
        m = rx.search(line)
        if not m:
            continue
        call, size, off = m.group(1), int(m.group(3)), int(m.group(4))
        got = int(m.group(5)) if m.group(5) else size
    n[call] += 1
    tot[call] += got
    if off % M == 0 and (size == M or size < M):
        ali[call] += got
for c in tot:
    if tot[c]:
        print(f"{c}: {n[c]} calls, {tot[c]} bytes, {100 * ali[c] / tot[c]:.2f}% in 16 MiB-aligned requests")
