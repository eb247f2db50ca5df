"""K(s) cost per state: the compiled table against one pgmpy variable-elimination query."""

import warnings

import numpy as np
import pytest


N = 10_000


@pytest.fixture(scope="module")
def states():
    rng = np.random.default_rng(0)
    return rng.normal(scale=[0.3, 0.8, 0.08, 0.6], size=(N, 4)).astype(np.float32)


def test_knowledge_single_state(benchmark, module, states):
    """One observation at a time, as the training loop calls it (discretisation included)."""
    rows = list(states)

    def run():
        for obs in rows:
            module(obs)

    benchmark(run)
    benchmark.extra_info["us_per_state"] = benchmark.stats.stats.median / N * 1e6


def test_knowledge_batched(benchmark, module, states):
    benchmark(module.batch, states)
    benchmark.extra_info["us_per_state"] = benchmark.stats.stats.median / N * 1e6


def test_pgmpy_variable_elimination_query(benchmark, module, states):
    from pgmpy.inference import VariableElimination

    warnings.filterwarnings("ignore")
    ve = VariableElimination(module.network)
    codes = module.abstraction.codes(states[:50])
    names = module.abstraction.names

    def run():
        for c in codes:
            ve.query(variables=["action"], evidence=dict(zip(names, c.tolist())), show_progress=False)

    benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["us_per_state"] = benchmark.stats.stats.median / len(codes) * 1e6
