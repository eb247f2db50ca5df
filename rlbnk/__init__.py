"""RLBNK: reinforcement learning from demonstration via Bayesian-network knowledge.

The method as a library, independent of any benchmark suite:

- :mod:`rlbnk.abstraction` - Negative/Small/Positive concepts (eq. 12) and the NIW threshold
  search (eq. 13-16).
- :mod:`rlbnk.knowledge` - the discrete Bayesian network fitted on abstract demonstrations
  (eq. 6-11) compiled into a lookup table, the knowledge module K(s) -> p (eq. 17).
- :mod:`rlbnk.policies` - the two hybrid policies, RLBNK-concat (eq. 18) and RLBNK-switch (eq. 19).
"""

from rlbnk.abstraction import Abstraction, discretize, niw, niw_search
from rlbnk.knowledge import KnowledgeModule
from rlbnk.policies import ConcatPolicy, SwitchPolicy

__all__ = [
    "Abstraction",
    "discretize",
    "niw",
    "niw_search",
    "KnowledgeModule",
    "ConcatPolicy",
    "SwitchPolicy",
]
