# Joint name map: Daz Studio / Poser figures -> the animtool rig.
#
# Each key under `joints` is a rig segment; its value names the source joint where the
# segment's bone starts (a list gives alternatives, the first present in the file is
# used). A mapping may add:
#   end:      the source joint where the bone ends (default: the joint mapped to the rig
#             segment's child; for a leaf, the joint's End Site or its only child);
#             null = no direction, the segment takes the source joint's rotation only
#   end_site: true = the bone ends at the End Site of `end` (or of `joint`)
#   twist:    the source joint whose rotation gives the twist about the bone (default:
#             the last joint before the bone's end)
#   toes:     (feet) the scheme's toe joint, the name exports give the toes under this
#             scheme (`generate --names`); default: the foot's `end`
#   note:     free text, shown in reports
#
# Names as in the Daz-friendly BVH conversions of the CMU database (cgspeed), with the
# Genesis 3/8 names (split bend/twist bones) as alternatives. The source's rest pose
# is measured from its OFFSETs (T-pose for these files).
name: daz
description: "Daz Studio / Poser figures (hip, abdomen, chest, lShldr, lThigh, ...; Genesis bend/twist names)"
rest_pose: T
joints:
  Hips: [hip]
  Spine:
    joint: [abdomen, abdomenLower]
    end: [neck, neckLower]
    note: "abdomen + chest (abdomenLower..chestUpper) are the rig's one trunk segment; twist from the chest"
  Head:
    joint: [head]
    end: null
    note: "rotation of the head only: the Daz head has eyes, not an end site, above it"
  LeftArm: [lShldr, lShldrBend]
  LeftForeArm: [lForeArm, lForearmBend]
  LeftHand:
    joint: [lHand]
    end: [lMid1, lMid2]
    note: "wrist to the middle finger's base"
  RightArm: [rShldr, rShldrBend]
  RightForeArm: [rForeArm, rForearmBend]
  RightHand:
    joint: [rHand]
    end: [rMid1, rMid2]
    note: "wrist to the middle finger's base"
  LeftUpLeg: [lThigh, lThighBend]
  LeftLeg: [lShin]
  LeftFoot:
    joint: [lFoot]
    toes: lToe
    note: "ankle to the End Site (toe tip) or lToe"
  RightUpLeg: [rThigh, rThighBend]
  RightLeg: [rShin]
  RightFoot:
    joint: [rFoot]
    toes: rToe
    note: "ankle to the End Site (toe tip) or rToe"
