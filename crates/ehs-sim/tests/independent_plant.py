#!/usr/bin/env python3
"""Independent high-accuracy integration of the EHS plant equations (docs/model.md).

Usage: independent_plant.py CONFIG.toml IN.csv OUT.csv

Reads the [plant] parameters from the TOML config (defaults as in docs/model.md for
missing keys), integrates the 3-state model (no valve lag) with SciPy's DOP853 at
rtol=1e-11 with the current held piecewise constant between the samples of IN.csv
(time_s,current_a), and writes time_s,theta_rad,omega_rad_s,pl_pa at those times.
Written separately from the Rust code on purpose: it shares the equations, not the code.
"""
import csv
import math
import sys
import tomllib

from scipy.integrate import solve_ivp

DEFAULTS = dict(J=1.0, B=5.0, R=0.05, piston_diameter=0.020, rod_diameter=0.010, eta=1.0,
                beta_e=7.0e8, Vt=3.0e-5, Ci=1.5e-13, Ce=1.0e-13, Cd=0.62, w=8.0e-3,
                Ps=10.0e6, rho=850.0, Kv=1.2827e-2, gravity_torque=23.5,
                laminar_band=0.2e6, current_limit=0.010)


def main(cfg_path, in_path, out_path):
    with open(cfg_path, "rb") as f:
        plant = {**DEFAULTS, **tomllib.load(f).get("plant", {})}
    p = plant
    eta = p["eta"]
    a1 = math.pi / 4 * (p["piston_diameter"] ** 2 - p["rod_diameter"] ** 2)
    a1r = a1 * p["R"]
    ctp = (1 + eta) / (1 + eta ** 3) * p["Ci"] + p["Ce"] / (1 + eta ** 2)
    cts = eta ** 2 * (eta ** 2 - 1) / ((1 + eta ** 2) * (1 + eta ** 3)) * p["Ce"]
    kh = 2 * (1 + eta ** 2) * p["beta_e"] / p["Vt"]
    band = p["laminar_band"]

    def root(dp):
        if abs(dp) >= band:
            return math.copysign(math.sqrt(abs(dp)), dp)
        x = dp / band
        return math.sqrt(band) * (1.25 * x - 0.25 * x ** 3)

    def rhs(_t, x, u):
        theta, omega, pl = x
        xv = p["Kv"] * u
        dp = p["Ps"] - pl if xv >= 0 else p["Ps"] + pl
        q = p["Cd"] * p["w"] * xv * root(dp) / math.sqrt(p["rho"])
        tl = p["gravity_torque"] * math.sin(theta)
        return [omega,
                (a1r * pl - p["B"] * omega - tl) / p["J"],
                kh * (-a1r * omega - ctp * pl - cts * p["Ps"] + q)]

    with open(in_path) as f:
        rows = [(float(r["time_s"]), float(r["current_a"])) for r in csv.DictReader(f)]
    x = [0.0, 0.0, 0.0]
    out = [(rows[0][0], *x)]
    lim = p["current_limit"]
    for (t0, u), (t1, _) in zip(rows, rows[1:]):
        u = max(-lim, min(lim, u))
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", rtol=1e-11, atol=1e-12, args=(u,))
        x = list(sol.y[:, -1])
        out.append((t1, *x))
    with open(out_path, "w") as f:
        f.write("time_s,theta_rad,omega_rad_s,pl_pa\n")
        for row in out:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:4])
