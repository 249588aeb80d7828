description: "The paper's literal mode 1 (eqs. 1-9 only): 300 N for 0.1 s from behind"
# Kudoh & Ikeuchi's planted model as written: the CoM law s_dd = k_s (s - s_ref) imposed
# exactly with no damping, the effort and w2 terms, no flight, the ZMP in the feet, the
# knee/ankle symmetry. Every EXTENSION of animtool/balance/params.py is switched off
# (or set so loose it never binds), so `--push paper` shows what the equations alone do.
push:
  force_N: 300
  from: behind
  start_s: 0.2
  duration_s: 0.1
clip:
  duration_s: 3.0
  fps: 30
balance:
  com_law: exact
  com_damping_per_s: 0.0
  w2_vertical: 1.0
  w_com_height: 0.0
  max_com_drop_m: 10.0
  max_vertical_force_bw: 100.0
  friction: 100.0
  w_posture: 0.0
  posture_boost: 0.0
  symmetry_lookahead_s: 0.0
  zmp_margin_m: 0.0
  require_com_over_support: false
  require_capture_point_in_support: false
  contact_at_step_end: false
  joint_speed_limits_rad_s: {Spine: 1000, Head: 1000, LeftArm: 1000, RightArm: 1000, LeftForeArm: 1000,
                             RightForeArm: 1000, LeftHand: 1000, RightHand: 1000}
  joint_limit_approach_s: 0.0
  root_angular_speed_rad_s: 1000.0
