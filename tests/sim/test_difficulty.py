import json

import numpy as np
import pytest

from dirigent.cli import main
from dirigent.sim.difficulty import Labels, OracleConfig, features, floor_rows, measure, references


def synthetic(n_people=4, n=300):
    """People whose wrists sit where the 'robot' hand is: learnable from keypoints."""
    kps, depths, ees, joints, who = [], [], [], [], []
    for p in range(n_people):
        t = np.arange(n) / 15.0
        hand = np.stack([np.sin(t * 0.3 + p), np.cos(t * 0.2 + p), np.sin(t * 0.5)], 1) * 0.1
        kp = np.zeros((n, 17, 3))
        depth = np.full((n, 17), 2.0)
        kp[:, 5, :2], kp[:, 6, :2] = (0.45, 0.4), (0.55, 0.4)  # shoulders
        kp[:, 7, :2], kp[:, 8, :2] = (0.42, 0.5), (0.58, 0.5)  # elbows
        kp[:, 9, 0], kp[:, 9, 1] = 0.4 + hand[:, 1], 0.5 + hand[:, 2]
        kp[:, 10, 0], kp[:, 10, 1] = 0.6 - hand[:, 1], 0.5 + hand[:, 2]
        depth[:, 9] = depth[:, 10] = 2.0 - hand[:, 0]
        kps.append(kp)
        depths.append(depth)
        ees.append(np.stack([hand, hand * [1, -1, 1]], 1) + [0.4, 0.0, 1.1])
        joints.append(np.concatenate([hand, hand, np.zeros((n, 2))], 1))
        who += [f"p{p}"] * n
    return Labels(
        keypoints=np.concatenate(kps),
        depth=np.concatenate(depths),
        ee=np.concatenate(ees),
        joints=np.concatenate(joints),
        participant=np.array(who),
        arm_idx=list(range(6)),
        hand_idx=[6, 7],
    )


def test_features_are_body_relative():
    lab = synthetic(2, 50)
    f = features(lab, np.arange(100), depth=True)
    assert f.shape == (100, 16)
    moved = Labels(**{**lab.__dict__, "keypoints": lab.keypoints + [0.1, 0.0, 0.0]})
    # Stepping aside moves the whole body: the 2D features do not change.
    np.testing.assert_allclose(features(moved, np.arange(100), False), features(lab, np.arange(100), False))


def test_oracles_learn_a_learnable_task_and_the_mean_pose_does_not():
    lab = synthetic()
    train = np.flatnonzero(lab.participant != "p3")
    test = np.flatnonzero(lab.participant == "p3")
    r = references(lab, train, test, OracleConfig(steps=600), depth_options=(True,))
    mean = r["mean_pose"]
    oracle = r["oracle_2d_depth"]
    for k in ("x_mm", "y_mm", "z_mm"):
        assert oracle[k] < 0.35 * mean[k], (k, oracle[k], mean[k])
    assert oracle["arm_joint_mse"] < 0.3 * mean["arm_joint_mse"]
    assert (
        r["floor"]["reference"] == "oracle_2d_depth"
    )  # chosen by the split (a new person), not by its error


def test_floor_rows_without_depth_miss_what_only_the_depth_shows():
    lab = synthetic()  # the hand's x is only in the keypoints' depth, its y and z in the image positions
    train = np.flatnonzero(lab.participant != "p3")
    groups = {"new": np.flatnonzero(lab.participant == "p3")}
    cfg = OracleConfig(steps=600)
    full = floor_rows(lab, train, groups, cfg)["new"]
    flat = floor_rows(lab, train, groups, cfg, depth=False)["new"]
    assert full["oracle"] == flat["oracle"] == "MLP"
    assert flat["axis_error_m"]["x"] > 3 * full["axis_error_m"]["x"]
    for k in "yz":
        assert flat["axis_error_m"][k] < 2 * full["axis_error_m"][k] + 0.005, k


def test_measure_reports_every_split():
    lab = synthetic(3, 120)
    res = measure(lab, holdout="p1", cfg=OracleConfig(steps=50), progress_bar=False)
    assert res["holdout"] == "p1"
    assert {"mean_pose", "oracle_2d_depth", "oracle_2d", "knn_2d_depth", "floor"} <= set(res["unseen_person"])
    assert res["random"]["knn_2d_depth"]["x_mm"] < 0.1 * res["random"]["mean_pose"]["x_mm"]  # frames repeat
    assert res["random"]["floor"]["reference"] == "knn_2d_depth"
    one = Labels(**{**lab.__dict__, "participant": np.full(len(lab.participant), "p0")})
    with pytest.raises(ValueError, match="two or more"):
        measure(one, cfg=OracleConfig(steps=5), progress_bar=False)
    assert set(res["per_participant"]) == {"p0", "p1", "p2"}
    with pytest.raises(ValueError, match="not a participant"):
        measure(lab, holdout="nobody", cfg=OracleConfig(steps=5), progress_bar=False)


def test_cli_on_a_recorded_dataset(tiny_dataset, tmp_path, capsys):
    root, _ = tiny_dataset
    out = tmp_path / "diff"
    code = main(
        ["sim", "difficulty", str(root), "--out", str(out), "--steps", "30", "--per-participant", "false"]
    )
    assert code == 0
    res = json.loads((out / "difficulty.json").read_text())
    assert res["unseen_person"]["mean_pose"]["frames"] > 0
    assert (out / "difficulty.png").stat().st_size > 1000
    text = (out / "difficulty.md").read_text()
    assert "pose oracle, MLP (2D + depth)" in text and "paper, DIRI fold 10" in text
    # the paper's fold 10 in our axes (printed 43 / 60 / 41: its x is up-down, its z the depth)
    assert "| paper, DIRI fold 10 | DIRIGENt on real images | | 41 | 60 | 43 |" in text
    assert main(["sim", "difficulty", str(root), "--holdout", "nobody", "--out", str(out)]) == 2
    assert "not a participant" in capsys.readouterr().err
