# animtool rig: the paper's 15-body, 34-DOF human model (Kudoh & Ikeuchi, fig. 2).
#
# Internal frame: x forward, y left, z up, metres; the zero configuration is a T-pose
# (arms out along +-y, palms down), standing on the floor z = 0, facing +x (BVH +Z).
#
# Lengths, positions and shape sizes are fractions of body height H (suffix _h);
# masses are fractions of body mass (mass_fraction). Sources:
#   [W] Winter D.A. (2009) Biomechanics and Motor Control of Human Movement, 4th ed.,
#       Wiley. Fig. 4.1 (segment lengths after Drillis & Contini 1966) and Table 4.1
#       (segment mass fractions and CoM locations after Dempster 1955).
#   [A] American Academy of Orthopaedic Surgeons (1965) Joint Motion: Method of
#       Measuring and Recording; average adult ranges as tabulated by Greene &
#       Heckman (1994) The Clinical Measurement of Joint Motion, AAOS.
#   [B] Bell A.L., Pedersen D.R., Brand R.A. (1990) J Biomech 23:617, hip joint centres
#       (inter-HJC distance about 0.1 H for an adult pelvis).
# Inertias are not tabulated here: they are computed with trimesh from the segment
# shapes below, scaled to each segment's mass, about the tabulated CoM.
#
# The DOF breakdown (34 joint DOF, as in the paper):
#   ball joints (3 DOF): Spine (lumbar, L4/L5), Head (neck, C7/T1), LeftArm, RightArm
#   (shoulders), LeftHand, RightHand (wrists, forearm twist included), LeftUpLeg,
#   RightUpLeg (hips), LeftFoot, RightFoot (ankles, subtalar included)  -> 10 x 3 = 30
#   hinges (1 DOF): LeftForeArm, RightForeArm (elbows), LeftLeg, RightLeg (knees) -> 4
# The pelvis (Hips) is a free-floating root (6 DOF more, so nv = 40): with both feet on
# the floor the feet's 12 contact constraints leave 28 DOF, the paper's phi.
#
# A ball joint is three hinges about body axes in the order given (R = R0 R1 R2):
# axes are chosen so that the gimbal singularity (middle angle +-90 deg) lies outside
# the joint's range of motion. Right-side segments mirror the left ones (mirror_of):
# offsets get y negated, axes x and z negated, so the same angle means the mirrored
# motion on both sides and the ranges are shared.
name: humanoid
description: "Kudoh & Ikeuchi 15-body 34-DOF human, Winter anthropometry, 1.70 m 65 kg"
height_m: 1.70
mass_kg: 65.0
segments:
  Hips:            # pelvis: L4/L5 to greater trochanter [W]; origin at mid hip joints
    parent: null
    offset_h: [0.0, 0.0, 0.530]          # hip (greater trochanter) height 0.530 H [W]
    mass_fraction: 0.142                 # pelvis [W]
    com_h: [0.0, 0.0, 0.0627]            # 0.105 of L4/L5 (0.600 H) -> trochanter [W]
    shapes:
      - {type: ellipsoid, center_h: [-0.005, 0.0, 0.040], radii_h: [0.060, 0.095, 0.055]}
  Spine:           # thorax + abdomen: C7/T1 to L4/L5 [W]
    parent: Hips
    offset_h: [0.0, 0.0, 0.070]          # L4/L5 at 0.600 H (iliac crest level)
    mass_fraction: 0.355                 # thorax 0.216 + abdomen 0.139 [W]
    com_h: [0.0, 0.0, 0.0955]            # mass-weighted thorax/abdomen CoMs [W]
    joint:
      axes: [y, x, z]                    # flexion(+)/extension, lateral bend, axial rotation
      range_deg: [[-25, 80], [-35, 35], [-45, 45]]   # thoracolumbar [A]
    shapes:
      - {type: ellipsoid, center_h: [0.0, 0.0, 0.075], radii_h: [0.058, 0.085, 0.085]}
      - {type: ellipsoid, center_h: [0.005, 0.0, 0.165], radii_h: [0.065, 0.105, 0.065]}
  Head:            # head and neck: C7/T1 to vertex [W]
    parent: Spine
    offset_h: [0.0, 0.0, 0.218]          # C7 at shoulder height 0.818 H [W]
    mass_fraction: 0.081                 # head + neck [W]
    com_h: [0.0, 0.0, 0.112]             # ear canal, about 0.930 H [W]
    joint:
      axes: [y, x, z]                    # flexion(+)/extension, lateral bend, rotation
      range_deg: [[-45, 45], [-45, 45], [-60, 60]]   # cervical [A]
    end_site_h: [0.0, 0.0, 0.182]        # vertex, 1.000 H
    shapes:
      - {type: capsule, a_h: [0.0, 0.0, 0.0], b_h: [0.0, 0.0, 0.050], radius_h: 0.030}
      - {type: ellipsoid, center_h: [0.012, 0.0, 0.112], radii_h: [0.060, 0.050, 0.070]}
  LeftArm:         # upper arm: shoulder to elbow [W]
    parent: Spine
    offset_h: [0.0, 0.1295, 0.218]       # shoulder width 0.259 H, height 0.818 H [W]
    mass_fraction: 0.028                 # upper arm [W]
    com_h: [0.0, 0.0820, 0.0]            # 0.436 of 0.188 H from the shoulder [W]
    joint:
      # R = Ry(plane) Rx(elevation) Ry(twist): Rx -90 deg hangs the arm down, Ry then
      # swings it in the sagittal plane (-90 deg: forward horizontal, -180: overhead),
      # Ry last twists it. Singular only with the arm straight out sideways (Rx = 0,
      # 90 deg abduction) or through the body, both outside the range below.
      axes: [y, x, y]
      range_deg: [[-180, 60], [-135, -15], [-90, 70]]  # flexion 180/extension 60, cross-body adduction 45 [A]
    shapes:
      - {type: capsule, a_h: [0.0, 0.0, 0.0], b_h: [0.0, 0.188, 0.0], radius_h: 0.025}
  LeftForeArm:     # forearm: elbow to wrist [W]
    parent: LeftArm
    offset_h: [0.0, 0.188, 0.0]          # elbow at 0.630 H [W]
    mass_fraction: 0.016                 # forearm [W]
    com_h: [0.0, 0.0624, 0.0]            # 0.430 of 0.145 H [W]
    joint:
      axes: [-z]                         # flexion(+): the hanging forearm comes forward
      range_deg: [[0, 150]]              # elbow [A]
    shapes:
      - {type: capsule, a_h: [0.0, 0.0, 0.0], b_h: [0.0, 0.145, 0.0], radius_h: 0.019}
  LeftHand:        # hand: wrist to knuckle II [W]
    parent: LeftForeArm
    offset_h: [0.0, 0.145, 0.0]          # wrist at 0.485 H [W]
    mass_fraction: 0.006                 # hand [W]
    com_h: [0.0, 0.0546, 0.0]            # 0.506 of 0.108 H [W]
    joint:
      axes: [y, x, z]                    # pronation/supination, flexion/extension, deviation
      range_deg: [[-80, 80], [-70, 80], [-20, 30]]   # forearm rotation, wrist [A]
    end_site_h: [0.0, 0.108, 0.0]        # fingertips, 0.377 H [W]
    shapes:
      - {type: box, center_h: [0.0, 0.054, 0.0], size_h: [0.050, 0.108, 0.018]}
  RightArm: {mirror_of: LeftArm}
  RightForeArm: {mirror_of: LeftForeArm, parent: RightArm}
  RightHand: {mirror_of: LeftHand, parent: RightForeArm}
  LeftUpLeg:       # thigh: hip to knee [W]
    parent: Hips
    offset_h: [0.0, 0.050, 0.0]          # inter-HJC 0.1 H [B]
    mass_fraction: 0.100                 # thigh [W]
    com_h: [0.0, 0.0, -0.1061]           # 0.433 of 0.245 H [W]
    joint:
      axes: [y, x, z]                    # extension(+)/flexion(-), abduction(+), rotation
      range_deg: [[-120, 30], [-30, 45], [-45, 45]]  # hip [A]
    shapes:
      - {type: capsule, a_h: [0.0, 0.0, -0.010], b_h: [0.0, 0.0, -0.245], radius_h: 0.040}
  LeftLeg:         # leg (shank): knee to ankle [W]
    parent: LeftUpLeg
    offset_h: [0.0, 0.0, -0.245]         # knee at 0.285 H [W]
    mass_fraction: 0.0465                # leg [W]
    com_h: [0.0, 0.0, -0.1065]           # 0.433 of 0.246 H [W]
    joint:
      axes: [y]                          # flexion(+)
      range_deg: [[0, 140]]              # knee [A]
    shapes:
      - {type: capsule, a_h: [0.0, 0.0, -0.005], b_h: [0.0, 0.0, -0.240], radius_h: 0.028}
  LeftFoot:        # foot: ankle to toe [W]
    parent: LeftLeg
    offset_h: [0.0, 0.0, -0.246]         # ankle at 0.039 H [W]
    mass_fraction: 0.0145                # foot [W]
    com_h: [0.0456, 0.0, -0.020]         # 0.50 ankle -> metatarsal head II [W]
    joint:
      axes: [y, x, z]                    # plantarflexion(+)/dorsiflexion, eversion(+), abduction
      range_deg: [[-20, 50], [-35, 15], [-20, 20]]   # ankle and subtalar [A]
    # Sole outline in the foot frame, z at the floor: foot length 0.152 H and width
    # 0.055 H [W]; the ankle sits 0.20 of the foot length in front of the heel (an
    # assumption: no tabulated figure was found; METHOD.md uses the same 0.052 m).
    # Points are counter-clockwise seen from above; narrower heel, widest at the ball.
    sole_h:
      - [-0.0304, -0.0180]
      - [0.0700, -0.0240]
      - [0.1100, -0.0240]
      - [0.1216, -0.0100]
      - [0.1216, 0.0240]
      - [0.0700, 0.0310]
      - [-0.0304, 0.0200]
    sole_z_h: -0.039
    ball_x_h: 0.0912                     # metatarsal head II: twice the foot CoM's 0.0456 [W]
    # The toes (the sole in front of the ball, massless) bend at the ball: a foot on its
    # toes keeps them flat on the floor up to this extension. Bojsen-Moller & Lamoreux
    # (1979, Acta Orthop Scand 50: 471-479): toe dorsiflexion at push-off peaks at 60 deg
    # barefoot, 45-50 deg in soft shoes, 25-30 deg in a stiff shoe; this rig is shod.
    toe_extension_max_deg: 50
    contact: true
    end_site_h: [0.1216, 0.0, -0.039]    # toe tip
    shapes:  # one box split at the ball line: the front part is the toes' (the toe joint's in exports)
      - {type: box, center_h: [0.0309, 0.0, -0.0215], size_h: [0.1206, 0.050, 0.035]}
      - {type: box, center_h: [0.1059, 0.0, -0.0215], size_h: [0.0294, 0.050, 0.035]}
  RightUpLeg: {mirror_of: LeftUpLeg}
  RightLeg: {mirror_of: LeftLeg, parent: RightUpLeg}
  RightFoot: {mirror_of: LeftFoot, parent: RightLeg}

# Shoes: the outsole extends the support beyond the bare foot (METHOD.md lists shoe heels
# as a legitimate support). A typical athletic outsole reaches about 10 mm behind the
# heel (counter and sole flare) and 15 mm beyond the toes; the shoe's thickness and
# compliance are not modelled (the sole stays at the floor). `humanoid-barefoot`
# removes it.
shoes:
  description: "athletic shoe outsole: +10 mm behind the heel, +15 mm beyond the toes"
  heel_m: 0.010
  toe_m: 0.015

poses:
  # The start pose most pushes begin from. Angles in degrees per joint axis; the
  # legs and the root are then solved so that the soles are flat on the floor, the
  # pelvis is upright and the CoM stands com_ahead_of_ankle_m in front of the ankles
  # (quiet standing: 4-5 cm, Winter 2009 ch. 9; METHOD.md's 0.045 m).
  standing:
    description: "quiet stance: arms down, knees 5 deg, CoM 4.5 cm ahead of the ankles"
    angles_deg:
      LeftArm: [0, -85, 0]
      RightArm: [0, -85, 0]
      LeftForeArm: [10]
      RightForeArm: [10]
      LeftLeg: [5]
      RightLeg: [5]
    stand:
      com_ahead_of_ankle_m: 0.045
  tpose:
    description: "the rest pose: T-pose, legs straight"
    angles_deg: {}
