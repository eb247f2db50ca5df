"""Room 1, what is run: the declarative registry (tasks, methods, suites, claims) and its one validator.

Everything here reads TOML data (``suites/config/``, ``suites/defs/``) into frozen dataclasses and
fails with one line naming the file, the field and what is allowed. Nothing here trains or reads runs.
"""
