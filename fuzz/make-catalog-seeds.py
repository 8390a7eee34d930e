#!/usr/bin/env python3
"""Writes the text catalog seeds of fuzz/seeds/ (docs/fuzzing.md): a few hip2.dat and tyc2.dat
records laid out byte for byte as the CDS ReadMe defines them (the layout of the readers' own
unit tests, adapters/catalogs/src/{hipparcos,tycho2}.rs), and a star CSV."""
import os, sys

out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "seeds")

def hip2_line(hip, ra, dec, pmra, pmdec, hp):
    s = (f"{hip:>6} {5:>3} {0} {1} {ra:>13.10f} {dec:>13.10f} {10.0:>7.2f} {pmra:>8.2f} "
         f"{pmdec:>8.2f} " + " ".join(f"{0.5:>6.2f}" for _ in range(5)) +
         f" {100:>3} {0.1:>5.2f} {0:>2} {0.0:>6.1f} {0:>4} {hp:>7.4f} {0.001:>6.4f} "
         f"{0.01:>5.3f} {0} {0.5:>6.3f} {0.01:>5.3f} {0.6:>6.3f}")
    while len(s) < 276:
        s += f"{0.1:>7.2f}"
    return s[:276]

def opt(v, w, p):
    return " " * w if v is None else f"{v:>{w}.{p}f}"

def tyc2_line(id3, pflag, mean, bt, vt, observed):
    has = mean is not None
    mra, mde, pmra, pmde = mean if has else (None,) * 4
    fields = [
        f"{id3[0]:04} {id3[1]:05} {id3[2]}", pflag, opt(mra, 12, 8), opt(mde, 12, 8),
        opt(pmra, 7, 1), opt(pmde, 7, 1),
        " 60" if has else "   ", " 61" if has else "   ",
        " 1.8" if has else "    ", " 1.9" if has else "    ",
        opt(1981.42 if has else None, 7, 2), opt(1979.73 if has else None, 7, 2),
        " 5" if has else "  ",
        opt(1.0 if has else None, 3, 1), opt(0.9 if has else None, 3, 1),
        opt(1.1 if has else None, 3, 1), opt(0.8 if has else None, 3, 1),
        opt(bt, 6, 3), opt(0.051 if bt is not None else None, 5, 3),
        opt(vt, 6, 3), opt(0.042 if vt is not None else None, 5, 3),
        "999", " ", "         ", f"{observed[0]:>12.8f}", f"{observed[1]:>12.8f}",
        "1.73", "1.62", " 71.3", " 68.9", " ", "-0.1",
    ]
    line = "|".join(fields)
    assert len(line) == 206, len(line)
    return line

def write(target, name, text):
    d = os.path.join(out, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "w", newline="") as f:
        f.write(text)

write("catalog_hip2", "hip2-two-stars.dat",
      hip2_line(32349, 1.7678185359, -0.2916993748, -546.01, -1223.07, -1.0876) + "\r\n" +
      hip2_line(91262, 4.8735545728, 0.6768909262, 200.94, 286.23, 0.0868) + "\n")
write("catalog_tycho2", "tyc2-three-stars.dat", "\n".join([
    tyc2_line((1, 8, 1), " ", (10.0, 20.0, 100.0, -200.0), 9.5, 9.0, (10.00001, 19.99999)),
    tyc2_line((4321, 1234, 2), "X", None, None, 11.2, (200.0, -45.0)),
    tyc2_line((9537, 12121, 3), "P", (359.5, 89.5, 0.0, 0.0), 12.3, None, (359.50001, 89.49999)),
]) + "\n")
write("catalog_csv", "stars.csv",
      "id,ra_deg,dec_deg,mag,pmra_mas_yr,pmdec_mas_yr\n"
      "1,101.28715533,-16.71611586,-1.46,-546.01,-1223.07\n"
      "2,279.23473479,38.78368896,0.03,200.94,286.23\n"
      "3,0.0,90.0,5.0,0,0\n")
write("catalog_csv", "minimal.csv", "ra_deg,dec_deg,mag\n10,20,5\n350.5,-89.9,11.9\n")

import struct
def gdr3(stars):
    b = b"GDR3" + struct.pack("<IQ", 1, len(stars))
    for s in stars:
        b += struct.pack("<qddfff", *s)
    return b
d = os.path.join(out, "catalog_gaia"); os.makedirs(d, exist_ok=True)
open(os.path.join(d, "gdr3-four-stars.bin"), "wb").write(gdr3([
    (-32349, 101.28715533, -16.71611586, -1.46, 0.0, 0.0),
    (4472832130942575872, 269.44850252, 4.73942005, 8.19, -801.55, 10362.39),
    (7600000000000, 0.0, 90.0, 9.9, 1.0, -1.0),
    (7600000000001, 360.0, -90.0, 5.0, 0.0, 0.0),
]))
