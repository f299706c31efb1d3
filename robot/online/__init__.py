"""The policy on the arm, tick by tick: the loop (:mod:`.loop`) on an executor (:mod:`.executor`, :mod:`.sim`), disturbances (:mod:`.disturb`), a run's policy (:mod:`.policy`)."""
