# NICO (Neuro-Inspired COmpanion), the robot of the EMIL dataset: the right arm only.
# NICO has no eye-camera frame in its description, so no camera link is defined.
name: nico
urdf: nico.urdf
base_link: "torso:11"
camera_link: null
actions: [r_shoulder_z, r_shoulder_y, r_arm_x, r_elbow_y, r_wrist_z, r_wrist_x]
arms:
  right:
    joints: [r_shoulder_z, r_shoulder_y, r_arm_x, r_elbow_y, r_wrist_z, r_wrist_x]
    end_effector: right_tcp
    keypoints: ["right_shoulder:11", "right_collarbone:11", "right_upper_arm:11", "right_lower_arm:11",
                "right_wrist:11", "right_palm:11", right_tcp]
collision: nico_collision.json

