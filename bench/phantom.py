# Synthetic benchmark volumes for the renderer (docs/performance.md, "Renderer").
# usage: python3 phantom.py N OUT.raw ct|u8   (ct: i16 HU phantom; u8: modulated Gaussian blob)
import struct, math, sys
n = int(sys.argv[1]); out = sys.argv[2]; kind = sys.argv[3]
c = (n - 1) / 2
buf = bytearray()
for z in range(n):
    for y in range(n):
        row = []
        for x in range(n):
            dx, dy, dz = (x - c) / n, (y - c) / n, (z - c) / n
            if kind == "ct":
                e = (dx / 0.42) ** 2 + (dy / 0.32) ** 2 + (dz / 0.45) ** 2
                v = -1000
                if e < 1:
                    v = 40
                    if e > 0.9: v = 10
                    # bone cylinder along z
                    r = math.hypot(dx, dy - 0.12)
                    if 0.06 < r < 0.1 and abs(dz) < 0.4: v = 900
                    if (dx - 0.15) ** 2 + (dy + 0.05) ** 2 + (dz - 0.1) ** 2 < 0.08 ** 2: v = 300
                row.append(v)
            else:
                r = math.sqrt(dx*dx + dy*dy + dz*dz)
                v = 255 * math.exp(-(r / 0.3) ** 2) * (0.6 + 0.4 * math.cos(20 * dx) * math.cos(17 * dy))
                row.append(int(max(0, min(255, v))))
        if kind == "ct":
            buf += struct.pack("<%dh" % n, *row)
        else:
            buf += bytes(row)
open(out, "wb").write(buf)
