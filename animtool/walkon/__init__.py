"""Walk on: after a recovery, return into the captured walk and go on walking.

:mod:`.cycle` extracts a loopable gait cycle from a retargeted walk, :mod:`.match` finds
the cycle frame that best matches a recovered state (motion matching features),
:mod:`.blend` blends into it (inertialization, feet held on the floor) and continues the
looped walk, :mod:`.variants` makes time-scaled and mirrored walks.
"""
