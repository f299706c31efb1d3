"""Whole jobs that write a folder: a drawing in simulation (:mod:`.draw`), the robustness benchmark (:mod:`.robustness`)."""
