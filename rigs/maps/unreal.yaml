# Joint name map: Unreal Engine mannequin -> the animtool rig. clavicle_*, spine_02..05,
# neck_02, ball_* and the fingers stay unmapped (ball_* is the foot bone's end).
# Entry syntax: see daz.yaml.
name: unreal
description: "Unreal Engine mannequin (pelvis, spine_01, neck_01, upperarm_l, thigh_l, calf_l, foot_l, ...)"
rest_pose: A
joints:
  Hips: [pelvis]
  Spine:
    joint: [spine_01]
    end: [neck_01]
    note: "spine_01..spine_05 are the rig's one trunk segment"
  Head:
    joint: [neck_01]
    end: [head]
    end_site: true
    twist: [head]
  LeftArm: [upperarm_l]
  LeftForeArm: [lowerarm_l]
  LeftHand:
    joint: [hand_l]
    end: [middle_01_l]
  RightArm: [upperarm_r]
  RightForeArm: [lowerarm_r]
  RightHand:
    joint: [hand_r]
    end: [middle_01_r]
  LeftUpLeg: [thigh_l]
  LeftLeg: [calf_l]
  LeftFoot:
    joint: [foot_l]
    end: [ball_l]
  RightUpLeg: [thigh_r]
  RightLeg: [calf_r]
  RightFoot:
    joint: [foot_r]
    end: [ball_r]
