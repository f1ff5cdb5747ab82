"""The simulated Mega2560: firmware state machine (:mod:`.engine`), mechanics
(:mod:`.mechanics`), pty/TCP hosting (:mod:`.server`) and fleets (:mod:`.fleet`)."""
