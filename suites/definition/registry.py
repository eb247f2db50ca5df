"""The declarative registry: tasks, methods and suites are TOML data files, validated on load. This
module is its one door (the names others import); each kind is read in its own module:
:mod:`~suites.definition.tasks`, :mod:`~suites.definition.methods`, :mod:`~suites.definition.suites`,
and a suite file's own tables in :mod:`~suites.definition.user_files`.

- ``suites/config/tasks.toml``: environments, the paper's features, NIW grids, experts.
- ``suites/config/methods.toml``: methods (learner, guide, options); a learner's hyperparameters
  are its config dataclass's defaults (``rlbnk_baselines.ppo.PPOConfig``...), overridden per task in
  ``suites/config/hyperparams/<learner>.toml`` and per method in its ``params``.
- ``suites/defs/<suite>.toml``: a suite = settings x methods x seeds, with budgets.

A suite file elsewhere (``run PATH``, :func:`suite_named`) may bring ``tasks.toml`` and
``methods.toml`` in its own folder: a table named like a built-in task or method overrides that
one's fields (merged over the built-in table, then validated), a new name adds one
(:func:`read_definitions`). Those tables travel with the suite as plain data (``Suite.definitions``,
the manifest, every trial spec), and :func:`extended` makes :func:`load_tasks` and
:func:`load_methods` return them merged in, wherever they run. A method may name a learner
plug-in, ``learner = "package.module:Factory"`` (:mod:`suites.definition.plugins`).

Their dataclasses are the schema (:mod:`suites.definition.schema` reads a table into them), so
any mistake is a :class:`DefinitionError` naming the file, the field and what is allowed, and a bad
definition stops the run before anything is trained.
"""

from __future__ import annotations

from suites.definition.methods import (ESTIMATORS, GUIDES, THRESHOLD_SOURCES, Method, check_params, config_class,
                                       load_hyperparams, load_methods)
from suites.definition.schema import DefinitionError, read_file
from suites.definition.suites import (CROSS_FIELDS, DEMO_MODES, MAX_EPISODES, MAX_SEEDS, MAX_TRIALS, OBS_NORMS,
                                      Setting, Suite, is_suite_path, list_suites, load_suite, noise_names,
                                      noise_setting_name, read_definitions, suite_named)
from suites.definition.tasks import DEMO_PROTOCOLS, Task, load_tasks
from suites.definition.user_files import USER_FILES, definitions_digest, extended
from suites.locations import CONFIG_DIR, DEFS_DIR

__all__ = ["DefinitionError", "Task", "Method", "Setting", "Suite", "load_tasks", "load_methods", "load_suite",
           "list_suites", "load_hyperparams", "config_class", "check_params", "noise_setting_name", "noise_names",
           "suite_named", "is_suite_path", "read_definitions", "extended", "definitions_digest", "read_file",
           "MAX_SEEDS", "MAX_EPISODES", "MAX_TRIALS", "CONFIG_DIR", "DEFS_DIR", "USER_FILES", "GUIDES", "ESTIMATORS",
           "THRESHOLD_SOURCES", "DEMO_PROTOCOLS", "DEMO_MODES", "OBS_NORMS", "CROSS_FIELDS"]
