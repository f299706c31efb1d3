"""The drawing scene: menagerie's Panda (:mod:`.model`), canvas ↔ paper (:mod:`.mapping`), the MjSpec scene with its pen (:mod:`.build`)."""
