"""Falls on a contact engine: the rig as MJCF (:mod:`.mjcf`), the Pinocchio <-> MuJoCo state
conventions (:mod:`.convert`), the simulated fall with its protective controller (:mod:`.fall`)
the generator's falling phase that runs it to the clip's end (:mod:`.phase`) and a geometric
judge of any clip's floor contacts (:mod:`.contacts`)."""
