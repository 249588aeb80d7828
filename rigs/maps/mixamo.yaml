# Joint name map: Adobe Mixamo -> the animtool rig. Mixamo uses the HumanIK names with a
# `mixamorig:` namespace (`mixamorig1:` ... also match: a namespace prefix is ignored when
# the exact name is absent) and `*_End` leaf joints. Entry syntax: see daz.yaml.
name: mixamo
description: "Adobe Mixamo (mixamorig:Hips, mixamorig:Spine, ..., HeadTop_End)"
rest_pose: T
joints:
  Hips: ["mixamorig:Hips"]
  Spine:
    joint: ["mixamorig:Spine"]
    end: ["mixamorig:Neck"]
    note: "Spine, Spine1, Spine2 are the rig's one trunk segment; twist from Spine2"
  Head:
    joint: ["mixamorig:Neck"]
    end: ["mixamorig:HeadTop_End", "mixamorig:Head"]
    twist: ["mixamorig:Head"]
    note: "neck base to the head top, twist from the head"
  LeftArm: ["mixamorig:LeftArm"]
  LeftForeArm: ["mixamorig:LeftForeArm"]
  LeftHand:
    joint: ["mixamorig:LeftHand"]
    end: ["mixamorig:LeftHandMiddle1"]
  RightArm: ["mixamorig:RightArm"]
  RightForeArm: ["mixamorig:RightForeArm"]
  RightHand:
    joint: ["mixamorig:RightHand"]
    end: ["mixamorig:RightHandMiddle1"]
  LeftUpLeg: ["mixamorig:LeftUpLeg"]
  LeftLeg: ["mixamorig:LeftLeg"]
  LeftFoot:
    joint: ["mixamorig:LeftFoot"]
    end: ["mixamorig:LeftToeBase"]
    note: "ankle to the ball of the foot"
  RightUpLeg: ["mixamorig:RightUpLeg"]
  RightLeg: ["mixamorig:RightLeg"]
  RightFoot:
    joint: ["mixamorig:RightFoot"]
    end: ["mixamorig:RightToeBase"]
    note: "ankle to the ball of the foot"
