#!/usr/bin/env python3
"""Reference values for vcc-arm's URDF loader from an independent rigid-body library (pinocchio,
PyPI package `pin`, which parses the URDF itself with urdfdom).

    python3 -m venv target/ref-venv && target/ref-venv/bin/pip install pin==4.1.0 numpy==2.4.6
    target/ref-venv/bin/python arm/tests/reference/gen_reference.py

writes arm/tests/data/reference.json: for each URDF and a few fixed random states the tip pose, the
tip's geometric Jacobian in base axes (LOCAL_WORLD_ALIGNED, linear rows first) and its time
derivative, M(q), g(q),
C(q, qd) qd, the Christoffel C(q, qd) qd_r (by polarisation of pinocchio's RNEA), the Slotine-Li
torque M qdd_r + C(q, qd) qd_r + g and the Slotine-Li regressor built from pinocchio's joint-torque
regressor, with its parameters per joint body in pinocchio's order
[m, m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz] about each joint frame (= the URDF child link frame).
Used only to generate these values; the Rust test `arm/tests/reference.rs` checks them.
"""
import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
MODELS = [
    ("robots/ur5.urdf", "flange"),
    ("robots/ur10e.urdf", "flange"),
    ("arm/tests/data/mixed.urdf", "tool"),
]


def rows(m):
    return [float(x) for x in np.asarray(m).reshape(-1)]


def main():
    rng = np.random.default_rng(20261217)
    out = {"generator": f"pinocchio {pin.__version__}", "models": []}
    for path, tip in MODELS:
        model = pin.buildModelFromUrdf(os.path.join(ROOT, path))
        data = model.createData()
        fid = model.getFrameId(tip)
        assert model.nq == 6 and model.nv == 6, path
        lo = np.maximum(model.lowerPositionLimit, -3.0)
        hi = np.minimum(model.upperPositionLimit, 3.0)
        states = []
        for _ in range(4):
            q = lo + (hi - lo) * rng.random(6)
            qd = rng.uniform(-1.5, 1.5, 6)
            qdr = rng.uniform(-1.5, 1.5, 6)
            qddr = rng.uniform(-3.0, 3.0, 6)
            pin.forwardKinematics(model, data, q)
            pin.updateFramePlacements(model, data)
            tipm = data.oMf[fid]
            jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
            pin.computeJointJacobiansTimeVariation(model, data, q, qd)
            pin.updateFramePlacements(model, data)
            jdot = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED).copy()
            m = pin.crba(model, data, q)
            m = np.triu(m) + np.triu(m, 1).T
            z = np.zeros(6)
            g = pin.computeGeneralizedGravity(model, data, q).copy()

            def c(v):
                return pin.rnea(model, data, q, v, z).copy() - g

            cqd = c(qd)
            c_qdr = (c(qd + qdr) - c(qd - qdr)) / 4.0
            tau_sl = m @ qddr + c_qdr + g

            def y(v, a):
                return pin.computeJointTorqueRegressor(model, data, q, v, a).copy()

            ysl = y(z, qddr) + (y(qd + qdr, z) - y(qd - qdr, z)) / 4.0
            states.append({
                "q": rows(q), "qd": rows(qd), "qdr": rows(qdr), "qddr": rows(qddr),
                "tip_r": rows(tipm.rotation), "tip_p": rows(tipm.translation),
                "jacobian": rows(jac), "jacobian_dot": rows(jdot), "mass": rows(m), "gravity": rows(g),
                "c_qd": rows(cqd), "c_qdr": rows(c_qdr), "tau_sl": rows(tau_sl),
                "regressor": rows(ysl),
            })
        params = [rows(model.inertias[i].toDynamicParameters()) for i in range(1, model.njoints)]
        out["models"].append({"urdf": path, "tip": tip, "params": params, "states": states})
    dst = os.path.join(ROOT, "arm", "tests", "data", "reference.json")
    with open(dst, "w") as fh:
        json.dump(out, fh, indent=0)
    print(f"wrote {dst}")


if __name__ == "__main__":
    main()
