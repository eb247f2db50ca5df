"""Room 2, running it: plan -> trial specs -> Ray Tune -> per-trial records in a run folder.

``runner`` plans a suite and schedules its trials, ``manifest`` records the run, ``trial`` runs one
(setting, method, seed) in a worker, ``artifacts``/``demos`` build what trials share, ``evaluation``
runs the batched noise rollouts, ``raysession`` starts Ray safely, ``provenance`` and
``calibration`` measure the environment. It writes through :mod:`suites.store`.
"""
