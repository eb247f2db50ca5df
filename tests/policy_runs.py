"""Small run folders made by running trials directly (no Ray), for the tests of saved policies
(``test_policies.py``, ``test_watch.py``, ``test_reevaluate.py``)."""

from suites.definition.registry import load_suite
from suites.execution.plan import artifact_key, plan
from suites.execution.runner import prepare_artifacts
from suites.execution.trial import make_spec, run_trial
from suites.store import runs


def trial_specs(suite, run_dir, cases, episodes, seeds=(0,), params=None):
    """One block spec per (setting, method) of ``cases``, at the suite's smoke budget with ``episodes``
    training episodes; ``params``: {method: hyperparameters to change}. Builds only their artifacts."""
    the_plan = plan(load_suite(suite), seeds=1, episodes=episodes, smoke=True)
    chosen = [next(t for t in the_plan.trials if (t.setting.name, t.method.name) == case) for case in cases]
    artifacts = prepare_artifacts(the_plan, run_dir, trials=chosen, log=lambda *_: None)
    return [make_spec(run_dir, suite, t.setting, t.method, list(seeds), t.episodes,
                      {**t.params, **(params or {}).get(t.method.name, {})}, *artifacts[artifact_key(t)],
                      noise_rollouts=t.setting.noise_rollouts)
            for t in chosen]


def run_folder(suite, run_dir, cases, episodes, seeds=(0,), params=None):
    """Run the blocks of ``cases`` into ``run_dir`` and gather their records, as the driver does."""
    specs = trial_specs(suite, run_dir, cases, episodes, seeds, params)
    for spec in specs:
        run_trial(spec)
    runs.combine(run_dir)
    return specs
