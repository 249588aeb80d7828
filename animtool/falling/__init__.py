"""Falls on a contact engine: the rig as MJCF (:mod:`.mjcf`), the Pinocchio <-> MuJoCo state
conventions (:mod:`.convert`), the simulated fall with its protective controller (:mod:`.fall`)
and a geometric judge of any clip's floor contacts (:mod:`.contacts`)."""
