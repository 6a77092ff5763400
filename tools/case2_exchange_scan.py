"""How far from the receiver's site case 2 meets, for scene variations, without the plant.

It models the DS receiver (``receiver.site_reach: ds``), which the shipped presets no
longer use in cases 2-3 (README, "The approach": with it no variation reached 5 cm).

A kinematic model of the two hands of Table 2's cases 1 and 2: both driven by the shipped
default model's pose DS (as in the simulation: the giver toward the receiver's hand with
the grasp offset; the receiver toward the giver's hand in case 1 and toward the site in
case 2), each twist through the 30 ms first-order filter and the 1 m/s cap, integrated
every 10 ms; the receiver "closes" when its hand is within the reach tolerance (2 cm,
0.3 rad) of its grasp target on the giver's hand and stops there. Case 2's site is case
1's exchange (the paper's design). It runs in seconds per variation, where the full
simulation takes a minute, and reads 3.2 cm where the simulation reads 2.9 cm for the
shipped scene.

    .venv/bin/python tools/case2_exchange_scan.py

prints, per variation, the case-1 close time, each hand's chord to the exchange in case 1
and case 2's close time and exchange-to-site distance (README, "The approach").
"""

from __future__ import annotations

import numpy as np

from handover_drake import geometry as geo
from handover_drake.scenario import load_scenario
from handover_drake.scenario.controller_parts import load_pose_ds
from handover_drake.scenario.frames import hand_target_offset
from handover_drake.scenario.simulate import simulate
from handover_drake.systems.poses import pose_from_vector, pose_vector

DT = 0.01
FILTER_TIME = 0.03
MAX_SPEED = 1.0


def _compose(x, X):
    return pose_vector(pose_from_vector(x) @ X)


def _angle(Q1, Q2) -> float:
    return float(np.linalg.norm(geo.quaternion_to_axis_angle(
        geo.quaternion_product(geo.quaternion_inverse(Q1), Q2))))


def run(case, g0, r0, site=None, giver_speed=1.0, receiver_speed=1.0, delay=0.0,
        tol=0.02, angle_tol=0.3, duration=4.0):
    """One kinematic handover; returns (close time, giver pose, receiver pose)."""
    s = load_scenario("moving")
    gds = load_pose_ds(None, s, giver_speed)
    rds = load_pose_ds(gds.model, s, receiver_speed)
    goff = hand_target_offset(s.grasp_separation, True)
    roff = hand_target_offset(s.grasp_separation, False)
    g, r = np.array(g0, float), np.array(r0, float)
    vg, vr = np.zeros(6), np.zeros(6)
    a = DT / (FILTER_TIME + DT)
    for i in range(int(duration / DT)):
        t = i * DT
        grasp = _compose(g, roff)
        if np.linalg.norm(r[:3] - grasp[:3]) < tol and _angle(grasp[3:], r[3:]) < angle_tol:
            return t, g, r
        gt = _compose(r, goff)
        rt = grasp if case == "moving" else _compose(site, roff)
        Vg = np.concatenate(gds.twist(g[:3], g[3:], gt[:3], gt[3:]))
        Vr = (np.concatenate(rds.twist(r[:3], r[3:], rt[:3], rt[3:])) if t >= delay
              else np.zeros(6))
        for V in (Vg, Vr):
            n = np.linalg.norm(V[:3])
            if n > MAX_SPEED:
                V *= MAX_SPEED / n
        vg += a * (Vg - vg)
        vr += a * (Vr - vr)
        g[:3], g[3:] = geo.integrate_pose(g[:3], g[3:], vg, DT)
        r[:3], r[3:] = geo.integrate_pose(r[:3], r[3:], vr, DT)
    return float("nan"), g, r


def case2_gap(g0, r0, **kw):
    t1, g1, r1 = run("moving", g0, r0, **kw)
    site = g1.copy()
    t2, _, r2 = run("mixed", g0, r0, site=site, **kw)
    roff = hand_target_offset(load_scenario("moving").grasp_separation, False)
    gap = float(np.linalg.norm(r2[:3] - _compose(site, roff)[:3]))
    chord_g = float(np.linalg.norm(g1[:3] - g0[:3]))
    chord_r = float(np.linalg.norm(r1[:3] - r0[:3]))
    return t1, chord_g, chord_r, t2, gap


def main():
    logs = simulate("moving", duration=0.02).logs
    g0, r0 = logs["giver_pose"][0], logs["receiver_pose"][0]
    mid = 0.5 * (g0[:3] + r0[:3])
    rows = [("shipped scene", g0, r0, {})]
    rows += [(f"receiver starts {d} s late", g0, r0, {"delay": d}) for d in (0.2, 0.4)]
    for f in (0.65, 0.8, 1.3):
        g, r = g0.copy(), r0.copy()
        g[:3], r[:3] = mid + f * (g0[:3] - mid), mid + f * (r0[:3] - mid)
        rows.append((f"hands {f:g}x as far apart", g, r, {}))
    for axis, deg in (((1, 0, 0), -40), ((0, 0, 1), -40)):
        r = r0.copy()
        r[3:] = geo.quaternion_product(r0[3:], geo.axis_angle_to_quaternion(
            np.radians(deg) * np.asarray(axis, float)))
        rows.append((f"receiver hand turned {deg} deg about its {'xyz'[axis.index(1)]}", g0, r, {}))
    rows += [(f"receiver x{v} (all cases)", g0, r0, {"receiver_speed": v}) for v in (0.7, 0.5)]
    rows += [(f"giver x{v} (all cases)", g0, r0, {"giver_speed": v}) for v in (1.2, 1.5)]
    rows += [("reach tolerance 4 cm", g0, r0, {"tol": 0.04})]
    print("| variation | case 1 close s | case 1 chords giver / receiver m | case 2 close s "
          "| case 2 exchange to site cm |")
    print("|---|---|---|---|---|")
    for name, g, r, kw in rows:
        t1, cg, cr, t2, gap = case2_gap(g, r, **kw)
        print(f"| {name} | {t1:.2f} | {cg:.2f} / {cr:.2f} | {t2:.2f} | {100 * gap:.1f} |",
              flush=True)


if __name__ == "__main__":
    main()
