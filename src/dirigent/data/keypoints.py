"""The keypoint convention of the dataset's `observation.human_keypoints*` features: COCO-17."""

from __future__ import annotations

# [17 * 3]: u, v in [0, 1] image coordinates, visibility (0 = not in view)
KEYPOINTS_KEY = "observation.human_keypoints"
# [17]: each keypoint's depth along the camera's optical axis, metres
KEYPOINTS_DEPTH_KEY = "observation.human_keypoints_depth"
# A real detector's (`dirigent data detect-poses`): [17 * 3] u, v, score, and [17 * 3] world landmarks (m,
# hip-centred, z towards the camera negative). Its depths for the pose3d image: the nominal distance of a
# demonstrator plus the landmark's z (BlazePose gives no absolute distance).
DETECTED_KEY = "observation.human_keypoints_detected"
DETECTED_3D_KEY = "observation.human_keypoints_detected_3d"
DETECTED_DEPTH_OFFSET_M = 1.75

COCO17 = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
# The arm keypoints (what a demonstrator moves) and the rest (fixed to the torso and the head), in COCO order.
COCO17_ARMS = ("left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist")
COCO17_TORSO = tuple(name for name in COCO17 if name not in COCO17_ARMS)
# Index of each keypoint's left/right counterpart (itself for the nose): the keypoints of a mirrored person.
COCO17_FLIP = tuple(
    COCO17.index(n.replace("left_", "@").replace("right_", "left_").replace("@", "right_")) for n in COCO17
)
COCO17_SKELETON = (
    (15, 13),
    (13, 11),
    (16, 14),
    (14, 12),
    (11, 12),
    (5, 11),
    (6, 12),
    (5, 6),
    (5, 7),
    (6, 8),
    (7, 9),
    (8, 10),
    (1, 2),
    (0, 1),
    (0, 2),
    (1, 3),
    (2, 4),
    (3, 5),
    (4, 6),
)
