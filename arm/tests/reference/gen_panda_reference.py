#!/usr/bin/env python3
"""Reference values for the 7-joint Franka Panda (robots/panda.urdf) from pinocchio (PyPI `pin`),
which parses the URDF itself with urdfdom: the same set-up as gen_reference.py,

    python3 -m venv target/ref-venv && target/ref-venv/bin/pip install pin==4.1.0 numpy==2.4.6
    target/ref-venv/bin/python arm/tests/reference/gen_panda_reference.py

writes arm/tests/data/panda_reference.json: for a few fixed random states inside the joint
ranges the tip (panda_link8) pose, its geometric Jacobian in base axes (LOCAL_WORLD_ALIGNED,
linear rows first, 6 x 7) and its time derivative, M(q), g(q), C(q, qd) qd and the Christoffel
C(q, qd) qd_r (polarisation of pinocchio's RNEA). Used only to generate these values; the Rust
test `arm/tests/panda_reference.rs` checks them.
"""
import json
import os

import numpy as np
import pinocchio as pin

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", "..", ".."))
URDF = "robots/panda.urdf"
TIP = "panda_link8"


def rows(m):
    return [float(x) for x in np.asarray(m).reshape(-1)]


def main():
    rng = np.random.default_rng(20261217)
    model = pin.buildModelFromUrdf(os.path.join(ROOT, URDF))
    data = model.createData()
    fid = model.getFrameId(TIP)
    assert model.nq == 7 and model.nv == 7
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    states = []
    for _ in range(4):
        q = lo + (hi - lo) * rng.random(7)
        qd = rng.uniform(-1.5, 1.5, 7)
        qdr = rng.uniform(-1.5, 1.5, 7)
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        tipm = data.oMf[fid]
        jac = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        pin.computeJointJacobiansTimeVariation(model, data, q, qd)
        pin.updateFramePlacements(model, data)
        jdot = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL_WORLD_ALIGNED).copy()
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        z = np.zeros(7)
        g = pin.computeGeneralizedGravity(model, data, q).copy()

        def c(v):
            return pin.rnea(model, data, q, v, z).copy() - g

        states.append({
            "q": rows(q), "qd": rows(qd), "qdr": rows(qdr),
            "tip_r": rows(tipm.rotation), "tip_p": rows(tipm.translation),
            "jacobian": rows(jac), "jacobian_dot": rows(jdot), "mass": rows(m), "gravity": rows(g),
            "c_qd": rows(c(qd)), "c_qdr": rows((c(qd + qdr) - c(qd - qdr)) / 4.0),
        })
    out = {"generator": f"pinocchio {pin.__version__}", "urdf": URDF, "tip": TIP,
           "states": states}
    dst = os.path.join(ROOT, "arm", "tests", "data", "panda_reference.json")
    with open(dst, "w") as fh:
        json.dump(out, fh, indent=0)
    print(f"wrote {dst}")


if __name__ == "__main__":
    main()
