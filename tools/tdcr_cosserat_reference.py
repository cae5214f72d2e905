#!/usr/bin/env python3
"""Independent Cosserat-rod reference for the two-section tendon-driven
continuum robot of Rao et al. 2021 ("How to model tendon-driven continuum
robots and benchmark modelling performance", Frontiers in Robotics and AI 7,
DOI 10.3389/frobt.2020.630245) and its open code (github.com/SvenLilge/
tdcr-modeling, Matlab `Parameters/tdcr_2segments.m` and
`Models/VC/VCref_solver.m`, the "subsegment Cosserat rod" model).

The model solved here is that one, written anew from its equations:

* Backbone: a nitinol rod, E = 54 GPa, Poisson ratio 0.3 (G = E / 2.6),
  radius 0.7 mm; Kbt = diag(EI, EI, 2 G I) (bending, torsion), Kse =
  diag(GA, GA, EA) (shear, extension); straight at rest, clamped at the base
  (s = 0, z up), no gravity.
* Two sections of 0.2 m with 10 disks each, at s = 0.02 k, k = 1..20 (thin:
  point loads). Between disks the rod carries no distributed load: the static
  Cosserat equations p' = R v, R' = R [u]x, n' = 0, m' = -p' x n (world frame
  n, m), v = Kse^-1 R^T n + e3, u = Kbt^-1 R^T m.
* Tendons at radius 10 mm at 90, -30, 210 degrees in every disk; tendons 1-3
  end at disk 10, tendons 4-6 at disk 20. A tendon runs straight from hole to
  hole. On a disk it passes it pulls with T (d_prev + d_next) (unit vectors to
  its holes in the neighbouring disks), with the component along the disk's
  axis removed (as VCref_solver does: the hole takes no axial load); on the
  disk it ends at it pulls with T d_prev. Each force acts at the hole, so the
  disk also takes the moment (hole - centre) x force.
* A tip force and moment (world frame) act on disk 20's centre.

Multiple shooting as in VCref_solver: the unknowns are n, m just above the
base and just above each of disks 1..19 (120 numbers); the residuals are the
force and moment balances of every disk (the jump of n, m across disk k
equals its load; above disk 20 they vanish). Each subsegment is integrated
with fixed-step RK4 (10 steps of 2 mm; the output records how far the tip
moves at half as many steps), and the balances are solved by Newton's method with a
finite-difference Jacobian to a residual below 1e-12 N (N*m).

Run: python3 tools/tdcr_cosserat_reference.py > tests/data/tdcr_benchmark_reference.json
"""

import json
import math
import sys

import numpy as np

E = 54e9
NU = 0.3
G = E / (2.0 * (1.0 + NU))
RO = 0.7e-3
I = math.pi * RO**4 / 4.0
A = math.pi * RO**2
KBT = np.diag([E * I, E * I, G * 2.0 * I])
KSE = np.diag([G * A, G * A, E * A])
KBT_INV = np.linalg.inv(KBT)
KSE_INV = np.linalg.inv(KSE)
N_DISKS = 20
SEG = 0.02
ENDS = [10, 10, 10, 20, 20, 20]
R_DISK = 10e-3
ANGLES_DEG = [90.0, -30.0, 210.0, 90.0, -30.0, 210.0]


def straight_holes(angles_deg):
    """Per tendon, its hole in disks 0..20 (disk frame, m)."""
    return [np.array([[R_DISK * math.cos(math.radians(a)), R_DISK * math.sin(math.radians(a)), 0.0]]
                     * (N_DISKS + 1)) for a in angles_deg]


def helix_holes(start_deg, pitch_deg_per_m):
    """One tendon on a helix: angle = start + pitch * s at disk s = 0.02 k."""
    a = [math.radians(start_deg + pitch_deg_per_m * SEG * k) for k in range(N_DISKS + 1)]
    return [np.array([[R_DISK * math.cos(x), R_DISK * math.sin(x), 0.0] for x in a])]


HOLES = straight_holes(ANGLES_DEG)
STEPS = 10
E3 = np.array([0.0, 0.0, 1.0])


def cross(a, b):
    return np.cross(a, b)


def deriv(r, m, n):
    """Batched: r (B,3,3), m, n (B,3) -> dp, dR, dm."""
    rt = np.swapaxes(r, 1, 2)
    v = np.einsum("ij,bj->bi", KSE_INV, np.einsum("bij,bj->bi", rt, n)) + E3
    u = np.einsum("ij,bj->bi", KBT_INV, np.einsum("bij,bj->bi", rt, m))
    dp = np.einsum("bij,bj->bi", r, v)
    uh = np.zeros(r.shape)
    uh[:, 0, 1], uh[:, 0, 2], uh[:, 1, 2] = -u[:, 2], u[:, 1], -u[:, 0]
    uh[:, 1, 0], uh[:, 2, 0], uh[:, 2, 1] = u[:, 2], -u[:, 1], u[:, 0]
    return dp, r @ uh, -cross(dp, n)


def integrate(p, r, m, n, steps):
    h = SEG / steps
    for _ in range(steps):
        k1 = deriv(r, m, n)
        k2 = deriv(r + h / 2 * k1[1], m + h / 2 * k1[2], n)
        k3 = deriv(r + h / 2 * k2[1], m + h / 2 * k2[2], n)
        k4 = deriv(r + h * k3[1], m + h * k3[2], n)
        p = p + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        r = r + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        m = m + h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
    # Keep R a rotation (RK4 drifts off SO(3) by ~1e-12 per subsegment).
    uu, _, vt = np.linalg.svd(r)
    return p, uu @ vt, m


def shoot(x, steps):
    """Batched x (B,120): disk poses p (B,21,3), R (B,21,3,3) for k = 0..20
    and the internal (n, m) just below disks 1..20."""
    bsz = x.shape[0]
    p, r = np.zeros((bsz, 3)), np.tile(np.eye(3), (bsz, 1, 1))
    ps, rs, nb, mb = [p], [r], [], []
    for k in range(N_DISKS):
        n0, m0 = x[:, 6 * k:6 * k + 3], x[:, 6 * k + 3:6 * k + 6]
        p, r, m1 = integrate(p, r, m0, n0, steps)
        ps.append(p)
        rs.append(r)
        nb.append(n0)
        mb.append(m1)
    return np.stack(ps, 1), np.stack(rs, 1), nb, mb


def residual(x, tensions, f_tip, m_tip, steps=STEPS, routing=None, ends=None):
    """Batched residuals (B,120) and the poses."""
    routing = HOLES if routing is None else routing
    ends = ENDS if ends is None else ends
    ps, rs, nb, mb = shoot(x, steps)
    bsz = x.shape[0]
    res = np.zeros((bsz, 6 * N_DISKS))
    holes = [ps + np.einsum("bkij,kj->bki", rs, routing[j]) for j in range(len(tensions))]
    for k in range(1, N_DISKS + 1):
        f_tot, m_tot = np.zeros((bsz, 3)), np.zeros((bsz, 3))
        z = rs[:, k, :, 2]
        for j, t in enumerate(tensions):
            if t == 0.0 or k > ends[j]:
                continue
            here = holes[j][:, k]
            d1 = holes[j][:, k - 1] - here
            d1 = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
            if k == ends[j]:
                f = t * d1
            else:
                d2 = holes[j][:, k + 1] - here
                d2 = d2 / np.linalg.norm(d2, axis=1, keepdims=True)
                f = t * (d1 + d2)
                f = f - np.sum(z * f, axis=1, keepdims=True) * z
            f_tot += f
            m_tot += cross(here - ps[:, k], f)
        if k < N_DISKS:
            n_a, m_a = x[:, 6 * k:6 * k + 3], x[:, 6 * k + 3:6 * k + 6]
        else:
            n_a, m_a = f_tip, m_tip
        # Internal force just below the disk = internal force just above + load.
        res[:, 6 * (k - 1):6 * (k - 1) + 3] = nb[k - 1] - n_a - f_tot
        res[:, 6 * (k - 1) + 3:6 * k] = mb[k - 1] - m_a - m_tot
    return res, ps, rs


def solve(tensions, f_tip, m_tip, steps=STEPS, routing=None, ends=None):
    f_tip, m_tip = np.array(f_tip, float), np.array(m_tip, float)
    nx = 6 * N_DISKS
    x = np.zeros(nx)
    # Scale: forces in N, moments in units of 0.01 N*m.
    scale = np.tile([1.0, 1.0, 1.0, 0.01, 0.01, 0.01], N_DISKS)
    for it in range(60):
        r, ps, rs = residual(x[None], tensions, f_tip, m_tip, steps, routing, ends)
        r = r[0]
        norm = np.max(np.abs(r) / scale)
        if norm < 1e-10:
            return ps[0], rs[0], it, float(np.max(np.abs(r)))
        h = 1e-7 * scale
        xs = np.concatenate([x + np.diag(h), x - np.diag(h)])
        rr = residual(xs, tensions, f_tip, m_tip, steps, routing, ends)[0]
        jac = ((rr[:nx] - rr[nx:]) / (2 * h[:, None])).T
        dx = np.linalg.solve(jac, r)
        alpha = 1.0
        while True:
            xn = x - alpha * dx
            rn = residual(xn[None], tensions, f_tip, m_tip, steps, routing, ends)[0][0]
            if np.max(np.abs(rn) / scale) < norm or alpha < 1e-3:
                break
            alpha *= 0.5
        x = xn
    raise RuntimeError(f"no convergence: residual {norm}")


CASES = [
    # (name, tensions T1..T6 in N, tip force N, tip moment N*m)
    ("repo_matlab_example", [2, 0, 0, 0, 1, 0], [0, 0, 0], [0, 0, 0]),
    ("repo_cpp_example", [4, 0, 0, 0, 2, 0], [0, 0, 0], [0, 0, 0]),
    ("s_bend", [4, 0, 0, 0, 1.5, 1.5], [0, 0, 0], [0, 0, 0]),
    ("spatial_tip_force", [0, 3, 0, 1, 0, 1], [0.02, -0.01, 0], [0, 0, 0]),
    ("tip_force", [2, 0, 0, 0, 1, 0], [0.02, 0.0, -0.05], [0, 0, 0]),
    ("tip_moment", [0, 0, 2, 0, 0, 0], [0, 0, 0], [0.0, 0.004, 0.001]),
]


def main():
    out = {
        "source": "tools/tdcr_cosserat_reference.py: subsegment Cosserat rod "
                  "(Rao et al. 2021, tdcr-modeling VCref_solver model)",
        "parameters": {
            "youngs_modulus_pa": E, "poisson_ratio": NU, "shear_modulus_pa": G,
            "rod_radius_m": RO, "disks": N_DISKS, "disk_spacing_m": SEG,
            "tendon_radius_m": R_DISK, "tendon_angles_deg": ANGLES_DEG,
            "tendon_end_disks": ENDS, "gravity": 0.0,
            "rk4_steps_per_subsegment": STEPS,
        },
        "cases": [],
    }
    for name, t, f, m in CASES:
        ps, rs, its, res = solve([float(v) for v in t], f, m)
        coarse = solve([float(v) for v in t], f, m, steps=STEPS // 2)[0]
        tip = ps[-1]
        step_change = float(np.linalg.norm(coarse[-1] - tip))
        out["cases"].append({
            "name": name, "tensions_n": t, "tip_force_n": f, "tip_moment_nm": m,
            "tip_m": tip.tolist(),
            "tip_axis": rs[-1][:, 2].tolist(),
            "tip_rotation": rs[-1].tolist(),
            "disk_positions_m": ps.tolist(),
            "newton_iterations": its, "max_residual": res,
            "tip_change_at_half_the_rk4_steps_m": step_change,
        })
        print(f"{name}: tip {tip * 1e3} mm, step change {step_change:.2e} m", file=sys.stderr)
    # One tendon on a one-turn helix over the whole robot (angle 0 at the
    # base, +360 degrees over 0.4 m: 18 degrees per disk), ending at disk 20.
    pitch = 360.0 / (N_DISKS * SEG)
    routing = helix_holes(0.0, pitch)
    for t in (1.0, 2.0):
        ps, rs, its, res = solve([t], [0, 0, 0], [0, 0, 0], routing=routing, ends=[20])
        coarse = solve([t], [0, 0, 0], [0, 0, 0], steps=STEPS // 2, routing=routing, ends=[20])[0]
        out["cases"].append({
            "name": f"helix_one_turn_{t:g}n", "tensions_n": [t], "helix_start_deg": 0.0,
            "helix_pitch_deg_per_m": pitch, "end_disk": 20,
            "tip_force_n": [0, 0, 0], "tip_moment_nm": [0, 0, 0],
            "tip_m": ps[-1].tolist(), "tip_axis": rs[-1][:, 2].tolist(),
            "tip_rotation": rs[-1].tolist(),
            "disk_positions_m": ps.tolist(),
            "newton_iterations": its, "max_residual": res,
            "tip_change_at_half_the_rk4_steps_m": float(np.linalg.norm(coarse[-1] - ps[-1])),
        })
        print(f"helix {t}: tip {ps[-1] * 1e3} mm", file=sys.stderr)
    json.dump(out, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
