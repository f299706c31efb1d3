"""What a drawing leaves: ink scored against the reward map (:mod:`.ink`), pictures and video (:mod:`.render`), a Rerun recording (:mod:`.rerun_log`)."""
