# A printer (or material) that bridges less: only 30 degree overhangs self-support.
direction: null
alpha_max: 30.0
