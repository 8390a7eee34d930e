#!/usr/bin/env python3
"""The focal-plane error against time of a constant and a time-varying calibration of a
drifting simulation (docs/time-varying.md), through `navcal los` only.

    thermal_eval.py NAVCAL SIM_DIR CONST.json TV.json

The truth is written as a calibration (its strict camera, mounting and drift coefficients in
the calibration JSON's `dependence`), so `navcal los --t --temp-c` evaluates all three the
same way. Prints, per sample time, the RMS and max angle (arcsec) over a 16 x 16 pixel grid.
"""
import json, math, subprocess, sys, tempfile, os

navcal, sim, const_path, tv_path = sys.argv[1:5]
truth = json.load(open(os.path.join(sim, "truth.json")))
tv = json.load(open(tv_path))
drift = truth["scenario"]["drift"]
t_calib = dict(tv)
t_calib["external"] = truth["true_mounting"]
t_calib["internal"] = dict(truth["true_camera"], model="strict")
t_calib["dependence"] = {
    "terms": truth["drift"]["terms"],
    "coefficients": [{"name": n, "unit": "", "value": v} for n, v in truth["drift"]["coefficients"]],
}
tmp = tempfile.mkdtemp()
truth_path = os.path.join(tmp, "truth-calib.json")
json.dump(t_calib, open(truth_path, "w"))
pix = os.path.join(tmp, "pixels.csv")
with open(pix, "w") as f:
    f.write("s,l\n")
    for i in range(16):
        for j in range(16):
            f.write(f"{i * 511 / 15},{j * 511 / 15}\n")


def los(calib, t, temp):
    out = subprocess.run([navcal, "los", "--calib", calib, "--pixels", pix, "--t", str(t),
                          "--temp-c", str(temp)], check=True, capture_output=True, text=True).stdout
    return [tuple(map(float, l.split(",")[2:])) for l in out.splitlines()[1:]]


def angle(a, b):
    c = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    return math.degrees(math.atan2(math.sqrt(sum(x * x for x in c)), sum(x * y for x, y in zip(a, b)))) * 3600


P = drift["orbit_period_s"]
print("t_s,temp_c,const_rms,const_max,tv_rms,tv_max")
worst = {"const": [], "tv": []}
for k in range(0, 37):
    t = k * P / 12  # every 7.5 min over three orbits
    temp = drift["temp_mean_c"] + drift["temp_amplitude_k"] * math.sin(2 * math.pi * t / P + math.radians(drift["temp_phase_deg"]))
    ref = los(truth_path, t, temp)
    row = [f"{t:.0f}", f"{temp:.2f}"]
    for name, path in (("const", const_path), ("tv", tv_path)):
        e = [angle(a, b) for a, b in zip(los(path, t, temp), ref)]
        rms = math.sqrt(sum(x * x for x in e) / len(e))
        worst[name].append(rms)
        row += [f"{rms:.3f}", f"{max(e):.3f}"]
    print(",".join(row))
for name, v in worst.items():
    print(f"# {name}: RMS over time {math.sqrt(sum(x * x for x in v) / len(v)):.3f}\", worst sample {max(v):.3f}\"")
