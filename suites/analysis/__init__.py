"""Room 3, what the runs say: records -> metrics, statistics, claim verdicts, report, leaderboard, gate.

It reads stored runs through :mod:`suites.store` and never imports :mod:`suites.execution`
(``tests/test_architecture.py`` checks it), so a report needs only a run folder.
"""
