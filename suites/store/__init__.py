"""The formats runs leave behind, shared by both rooms: execution writes them, analysis reads them.

- :mod:`suites.store.runs`: a run folder (per-trial records, the combined tidy records, the manifest);
- :mod:`suites.store.phases`: the kinds of rows in the records, and the one place that tells them apart;
- :mod:`suites.store.demos`: demonstration files (versioned, hashed transitions);
- :mod:`suites.store.knowledge`: knowledge-module files (NIW table, compiled module, summary).
"""
