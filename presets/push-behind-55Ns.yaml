description: "300 N for 0.183 s from behind (55 Ns): planted balance fails, one step saves it"
push:
  force_N: 300
  from: behind
  start_s: 0.2
  duration_s: 0.18333333
clip:
  duration_s: 3.0
  fps: 30
# When the reaction with the step settings falls or ends moving (CoM at 2 cm/s or more at
# the end), it is generated again with each of these (step keys over the step section), in
# order, and the first that stops the body is kept: the walk preset's four (README,
# "Strategies"; --set strategies=[] for none). A reaction that ends still never tries them.
strategies:
  - {first_foot: leading}            # the leading foot steps first (a walk's double support only)
  - {first_step_landing: capture}    # the first step lands at the capture point
  - {t_step_s: 0.3}                  # slower steps (0.3 s swing instead of 0.25)
  - {next_step_landing: leg_ratio}   # later steps by the paper's leg ratio too
