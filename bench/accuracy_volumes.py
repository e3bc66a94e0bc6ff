# Volumes for docs/accuracy.md (bench/accuracy.sh): an MR-like head and a thin-structure
# micro-CT-like phantom. usage: python3 accuracy_volumes.py mr|thin N OUT.raw
# mr: u16, N³, an ellipsoidal "head" (skin, grey matter shell, white matter core, ventricles),
#     a smooth bias field and Rician-like noise. thin: u8, N³, a lattice of thin rods (radius
#     0.6-1.2 voxels) and two thin spherical shells on a dark, slightly noisy background.
import math, random, struct, sys

kind, n, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
rnd = random.Random(7)
c = (n - 1) / 2
buf = bytearray()
if kind == "mr":
    for z in range(n):
        for y in range(n):
            row = []
            for x in range(n):
                dx, dy, dz = (x - c) / n, (y - c) / n, (z - c) / n
                e = (dx / 0.40) ** 2 + (dy / 0.46) ** 2 + (dz / 0.38) ** 2
                v = 0.0
                if e < 1:
                    v = 300.0  # skin / scalp
                    if e < 0.86:
                        v = 60.0  # skull (dark in T1)
                    if e < 0.78:
                        v = 650.0 + 60 * math.sin(dx * 40) * math.cos(dy * 35)  # grey matter, folded
                    if e < 0.55:
                        v = 900.0  # white matter
                    vent = ((dx - 0.05) / 0.05) ** 2 + (dy / 0.12) ** 2 + (dz / 0.08) ** 2
                    if vent < 1 or (((dx + 0.05) / 0.05) ** 2 + (dy / 0.12) ** 2 + (dz / 0.08) ** 2) < 1:
                        v = 180.0  # CSF
                    v *= 1.0 + 0.15 * dx + 0.1 * dz  # bias field
                g1, g2 = rnd.gauss(0, 25), rnd.gauss(0, 25)
                row.append(min(65535, int(round(math.hypot(v + g1, g2)))))
            buf += struct.pack(f"<{n}H", *row)
elif kind == "thin":
    rods = []
    for i in range(5):
        for j in range(5):
            a = 0.15 + 0.7 * i / 4
            b = 0.15 + 0.7 * j / 4
            rods.append((a * n, b * n, 0.6 + 0.15 * ((i + j) % 5)))
    for z in range(n):
        for y in range(n):
            row = []
            for x in range(n):
                v = 12 + rnd.randint(0, 6)
                for (rx, ry, rr) in rods:
                    # rods along z, and the same lattice along x
                    if (x - rx) ** 2 + (y - ry) ** 2 < rr * rr or (z - rx) ** 2 + (y - ry) ** 2 < rr * rr:
                        v = 220
                        break
                r = math.sqrt((x - c) ** 2 + (y - c) ** 2 + (z - c) ** 2)
                if abs(r - 0.30 * n) < 0.7 or abs(r - 0.42 * n) < 0.5:
                    v = 180
                row.append(v)
            buf += bytes(row)
else:
    sys.exit("kind must be mr or thin")
open(out, "wb").write(buf)
