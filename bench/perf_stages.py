#!/usr/bin/env python3
"""CPU time per stage of `convert`, from `perf script` output of a DWARF call-graph recording.

Each sample goes to the stage of its innermost frame that names one of the stage's functions
(bench/floor_profile.sh runs the recording). Prints samples, share and CPU-seconds per stage.
usage: perf_stages.py PERF_SCRIPT_TXT FREQUENCY_HZ
"""
import collections
import sys

# (stage, substrings of the function names that belong to it), matched innermost frame first
STAGES = [
    ("read (pread from the page cache, page faults of fresh slabs)", ["read_slab", "read_chunk_into"]),
    ("write (O_DIRECT pwrite of 16 MiB chunks)", ["ChunkWriter", "pwrite"]),
    ("2D value x gradient histogram (level 1)", ["StatsAccumulator", "stats::Axis"]),
    ("1D value histogram", ["ValueHistogram"]),
    ("downsample", ["downsample_plane", "mean_2x2x2"]),
    ("checksum (xxh3)", ["xxh3", "Checksummer"]),
    ("cut bricks with ghosts, min/max, level-0 counts (with the copy into the chunk)",
     ["cut_brick", "cut_row_counting", "cut_into"]),
    ("chunk set-up, placing rows", ["ContainerWriter::append", "put_row_raw", "place_raw",
                                     "Chunk::", "put_bricks", "encode_brick"]),
]
OTHER = "other (allocation, scheduling, start-up, kernel exit)"


def stage(frames):
    for f in frames:
        for name, keys in STAGES:
            if any(k in f for k in keys):
                return name
    return OTHER


def main():
    path, hz = sys.argv[1], float(sys.argv[2])
    counts = collections.Counter()
    threads = collections.Counter()
    total = 0
    for block in open(path, errors="replace").read().split("\n\n"):
        lines = [l.strip() for l in block.strip().split("\n") if l.strip()]
        if not lines:
            continue
        total += 1
        # "COMM TID TIME: ..." (COMM is the thread's name: vb-read, vb-pyramid, vb-pool-N ...)
        threads[lines[0].split()[0]] += 1
        counts[stage(lines[1:])] += 1
    print(f"{total} samples, {total / hz:.2f} CPU-s (perf's own overhead included)")
    for name, n in counts.most_common():
        print(f"  {100 * n / total:5.1f} %  {n / hz:5.2f} CPU-s  {name}")
    print("per thread: " + ", ".join(f"{t} {n / hz:.2f}" for t, n in threads.most_common()))


if __name__ == "__main__":
    main()
