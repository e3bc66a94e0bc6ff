"""Write floor for docs/performance.md: N MiB of random bytes written with 16 MiB pwrite calls,
timing each call (shows where the kernel starts throttling buffered writes).

usage: python3 bench/pwrite_floor.py OUT_FILE [MIB]   (default 352 MiB, the size of the 512³
--codec none container)
"""
import os
import sys
import time

out = sys.argv[1]
mib = int(sys.argv[2]) if len(sys.argv) > 2 else 352
chunk = 16 << 20
buf = os.urandom(chunk)
fd = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
t0 = time.perf_counter()
per = []
for i in range((mib << 20) // chunk):
    t = time.perf_counter()
    os.pwrite(fd, buf, i * chunk)
    per.append(time.perf_counter() - t)
os.close(fd)
os.remove(out)
print(f"{len(per)} pwrites of 16 MiB in {time.perf_counter() - t0:.3f} s; per call ms:",
      " ".join(f"{x * 1000:.0f}" for x in per))
