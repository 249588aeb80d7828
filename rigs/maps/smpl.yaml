# Joint name map: SMPL / SMPL-H body joints (24, as in BVH exports of SMPL fits) -> the
# animtool rig. L_Collar, R_Collar, Spine2 and the fingers of SMPL-H stay unmapped.
# Lower-case SMPL-X names are alternatives. Entry syntax: see daz.yaml.
name: smpl
description: "SMPL / SMPL-X body joints (Pelvis, L_Hip, L_Knee, L_Ankle, L_Shoulder, ...)"
rest_pose: T
joints:
  Hips: [Pelvis, pelvis]
  Spine:
    joint: [Spine1, spine1]
    end: [Neck, neck]
    note: "Spine1..Spine3 are the rig's one trunk segment; twist from Spine3"
  Head:
    joint: [Neck, neck]
    end: [Head, head]
    end_site: true
    twist: [Head, head]
    note: "neck base to the head (its End Site when there is one), twist from the head"
  LeftArm: [L_Shoulder, left_shoulder]
  LeftForeArm: [L_Elbow, left_elbow]
  LeftHand:
    joint: [L_Wrist, left_wrist]
    end: [L_Hand, left_middle1]
  RightArm: [R_Shoulder, right_shoulder]
  RightForeArm: [R_Elbow, right_elbow]
  RightHand:
    joint: [R_Wrist, right_wrist]
    end: [R_Hand, right_middle1]
  LeftUpLeg: [L_Hip, left_hip]
  LeftLeg: [L_Knee, left_knee]
  LeftFoot:
    joint: [L_Ankle, left_ankle]
    end: [L_Foot, left_foot]
    note: "ankle to the toes' base"
  RightUpLeg: [R_Hip, right_hip]
  RightLeg: [R_Knee, right_knee]
  RightFoot:
    joint: [R_Ankle, right_ankle]
    end: [R_Foot, right_foot]
    note: "ankle to the toes' base"
