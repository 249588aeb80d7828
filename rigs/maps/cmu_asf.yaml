# Joint name map: the CMU database's ASF/AMC bone names (as BVH joints, each at the start
# of its bone: lfemur at the hip joint, ltibia at the knee) -> the animtool rig.
# lhipjoint, upperback, thorax, upperneck, lclavicle, lthumb, ltoes stay unmapped.
# Entry syntax: see daz.yaml.
name: cmu_asf
description: "CMU ASF/AMC bone names (root/hip, lowerback, thorax, lhumerus, lradius, lfemur, ltibia, ...)"
rest_pose: T
joints:
  Hips: [root, hip, Hips, pelvis]
  Spine:
    joint: [lowerback]
    end: [lowerneck]
    note: "lowerback, upperback, thorax are the rig's one trunk segment; twist from the thorax"
  Head:
    joint: [lowerneck]
    end: [head]
    end_site: true
    twist: [head]
    note: "lowerneck to the head's End Site, twist from the head"
  LeftArm: [lhumerus]
  LeftForeArm: [lradius]
  LeftHand:
    joint: [lwrist]
    end: [lfingers, lhand]
    note: "wrist to the fingers' base"
  RightArm: [rhumerus]
  RightForeArm: [rradius]
  RightHand:
    joint: [rwrist]
    end: [rfingers, rhand]
    note: "wrist to the fingers' base"
  LeftUpLeg: [lfemur]
  LeftLeg: [ltibia]
  LeftFoot:
    joint: [lfoot]
    end: [ltoes]
    note: "ankle to the toes' base"
  RightUpLeg: [rfemur]
  RightLeg: [rtibia]
  RightFoot:
    joint: [rfoot]
    end: [rtoes]
    note: "ankle to the toes' base"
