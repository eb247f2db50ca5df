"""Kickstarted REINFORCE, a learner plug-in of the RLBNK suite (``learner.py``)."""

from kickstart_reinforce.learner import Config, KickstartedReinforce

__all__ = ["Config", "KickstartedReinforce"]
