"""The comparison learners and the base learner RLBNK plugs into.

Every learner takes an environment, a config dataclass and a seed, and yields one
:class:`rlbnk_baselines.records.EpisodeRecord` per finished episode.
"""
