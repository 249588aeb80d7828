# The default humanoid without shoes: the sole is the bare foot of Winter's tables.
extends: humanoid
name: humanoid-barefoot
description: "the humanoid barefoot (sole = Winter's foot, no shoe allowance)"
shoes: null
