"""The robot's ``kgrl`` subcommands: draw, demo, robustness, franka-sim (:mod:`.cli`), deploy (:mod:`.deploy`)."""
