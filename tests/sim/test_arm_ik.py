"""The compiled arm IK (`sim/arm_ik.py`) against the numpy solver it replaced and the numpy FK it shares.

tests/fixtures/arm_track.npz holds 120 frames of participant-00's left arm from a recording of simulator 3
(targets, postures, guide points) and what the numpy `ArmModel.track` of commit ee7dbd7 answered for them.
"""

from pathlib import Path

import numpy as np

from dirigent.sim import arm_ik
from dirigent.sim.human import HIGH, LOW, ArmModel, Guides
from dirigent.sim.participants import load_participants

FIXTURE = Path(__file__).parents[1] / "fixtures" / "arm_track.npz"


def test_compiled_fk_equals_the_numpy_fk():
    arms = ArmModel(load_participants(count=1)[0])
    rng = np.random.default_rng(0)
    for side in ("l", "r"):
        q = rng.uniform(LOW, HIGH, (50, 6))
        pts, axes = arms.fk(q, side)
        rest, ax, K, KK = arms._geometry(side)
        for n in range(len(q)):
            p1, w1 = np.empty((4, 3)), np.empty((6, 3))
            arm_ik.fk1(q[n], rest, ax, K, KK, p1, w1)
            np.testing.assert_allclose(p1, pts[n], atol=1e-12)
            np.testing.assert_allclose(w1, np.stack([a[n] for a in axes]), atol=1e-12)


def test_track_answers_as_the_numpy_solver_did():
    z = np.load(FIXTURE)
    person = next(p for p in load_participants() if p.name == str(z["person"]))
    arms, side = ArmModel(person), str(z["side"])
    guided = arms.track(z["targets"], side, z["pref"], guides=Guides(elbow=z["elbow"], wrist=z["wrist"]))
    np.testing.assert_allclose(guided, z["q_guided"], atol=1e-9)
    np.testing.assert_allclose(arms.track(z["targets"], side, z["pref"]), z["q_unguided"], atol=1e-9)


def test_ik_reaches_reachable_targets_within_the_limits():
    arms = ArmModel(load_participants(count=1)[0])
    rng = np.random.default_rng(1)
    for side in ("l", "r"):
        q_true = rng.uniform(LOW + 0.2, HIGH - 0.2, (40, 6))
        q_true[:, 4:] = 0.0
        targets = arms.fk(q_true, side)[0][:, 3]
        pref = np.tile([0.9, 0.3, 0.0, 0.9, 0.0, 0.0], (len(targets), 1))
        q = arms.ik(targets, side, pref, iterations=60)
        assert np.all(q >= LOW - 1e-12) and np.all(q <= HIGH + 1e-12)
        err = np.linalg.norm(arms.fk(q, side)[0][:, 3] - targets, axis=1)
        assert np.median(err) < 1e-3, err
        np.testing.assert_array_equal(q[:, 4:], pref[:, 4:])  # without guides the wrist keeps the posture's
