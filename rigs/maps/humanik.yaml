# Joint name map: Autodesk HumanIK / MotionBuilder names -> the animtool rig.
# Also cgspeed's "MotionBuilder-friendly" CMU conversions (LowerBack, Neck1, LHipJoint
# are extra joints there and stay unmapped). Entry syntax: see daz.yaml.
name: humanik
description: "Autodesk HumanIK / MotionBuilder (Hips, Spine, Spine1, Neck, Head, LeftArm, LeftUpLeg, ...)"
rest_pose: T
joints:
  Hips: [Hips]
  Spine:
    joint: [Spine]
    end: [Neck]
    note: "Spine..Spine9 are the rig's one trunk segment; twist from the last spine joint"
  Head:
    joint: [Neck]
    end: [Head]
    end_site: true
    twist: [Head]
    note: "neck and head are one rig segment: neck base to the head's End Site, twist from the head"
  LeftArm: [LeftArm]
  LeftForeArm: [LeftForeArm]
  LeftHand:
    joint: [LeftHand]
    end: [LeftHandMiddle1, LeftFingerBase]
    note: "wrist to the middle finger's base (else the hand's End Site)"
  RightArm: [RightArm]
  RightForeArm: [RightForeArm]
  RightHand:
    joint: [RightHand]
    end: [RightHandMiddle1, RightFingerBase]
    note: "wrist to the middle finger's base (else the hand's End Site)"
  LeftUpLeg: [LeftUpLeg]
  LeftLeg: [LeftLeg]
  LeftFoot:
    joint: [LeftFoot]
    end: [LeftToeBase]
    note: "ankle to the ball of the foot"
  RightUpLeg: [RightUpLeg]
  RightLeg: [RightLeg]
  RightFoot:
    joint: [RightFoot]
    end: [RightToeBase]
    note: "ankle to the ball of the foot"
