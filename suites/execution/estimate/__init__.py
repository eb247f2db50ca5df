"""How long a run will take, before it runs: measured speeds (rates.py, from ``calibrate``: calibrate.py,
and the published runs' block clocks), a block's expected seconds (cost.py), the run as a list
schedule on its CPUs (schedule.py: the dry-run and the block sizes), and the estimate held against a
finished run's clocks (accuracy.py: ``calibrate --check``)."""
