"""Pictures of the suite's environments: a frame of one row of a vector environment (``frames``), a
status band under it (``overlay``), frames to an animated GIF (``gif``). Used by ``python -m suites
watch``; nothing here steps an environment or changes its state."""
