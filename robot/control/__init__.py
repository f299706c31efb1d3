"""Control: the motion plan (:mod:`.motion`), mink IK and the position servos (:mod:`.ik`), the Franka's limits (:mod:`.limits`)."""
