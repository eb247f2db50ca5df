import itertools

import numpy as np
import pytest

from rlbnk.abstraction import Abstraction
from rlbnk.knowledge import KnowledgeModule

NAMES = ["x", "x_dot", "theta", "theta_dot"]
PAPER = [0.15, 0.8, 0.06, 0.0]


@pytest.mark.parametrize("estimator", ["mle", "bdeu"])
def test_table_equals_pgmpy_variable_elimination_for_all_81_states(cartpole_demos, estimator, rng):
    from pgmpy.inference import VariableElimination

    ab = Abstraction(NAMES, [0.05, 0.2, 0.04, 0.02])
    # the expert's states plus random ones, so that seen and unseen combinations both occur
    obs = np.concatenate([cartpole_demos.obs, rng.normal(scale=[0.2, 0.6, 0.06, 0.5], size=(300, 4))])
    actions = np.concatenate([cartpole_demos.actions, rng.integers(0, 2, 300)])
    km = KnowledgeModule.fit(ab, obs, actions, 2, estimator=estimator)
    assert 0 < (km.counts > 0).sum() < 81
    ve = VariableElimination(km.network)
    for codes in itertools.product(range(3), repeat=4):
        evidence = dict(zip(NAMES, codes))
        q = ve.query(variables=["action"], evidence=evidence, show_progress=False)
        idx = int(np.ravel_multi_index(codes, (3,) * 4))
        np.testing.assert_allclose(km.table[idx], q.values, rtol=0, atol=1e-12)


def test_mle_is_equation_9_counts_and_uniform_when_unseen():
    ab = Abstraction(["a"], [0.5])
    obs = np.array([[-1.0], [-1.0], [-1.0], [0.0]])
    actions = np.array([0, 0, 1, 1])
    km = KnowledgeModule.fit(ab, obs, actions, 2)
    np.testing.assert_allclose(km.table[0], [2 / 3, 1 / 3])  # Negative: counts 2, 1
    np.testing.assert_allclose(km.table[1], [0.0, 1.0])  # Small: one sample of action 1
    np.testing.assert_allclose(km.table[2], [0.5, 0.5])  # Positive: never seen -> 1/r_i
    bdeu = KnowledgeModule.fit(ab, obs, actions, 2, estimator="bdeu")
    # BDeu(ess 5): pseudo-count 5 / (3 parent states * 2 actions) per cell
    alpha = 5 / 6
    np.testing.assert_allclose(bdeu.table[0], [(2 + alpha) / (3 + 2 * alpha), (1 + alpha) / (3 + 2 * alpha)])


def test_call_discretises_and_looks_up(cartpole_demos):
    ab = Abstraction(NAMES, PAPER)
    km = KnowledgeModule.fit(ab, cartpole_demos.obs, cartpole_demos.actions, 2)
    batch = km.batch(cartpole_demos.obs[:200])
    singles = np.stack([km(o) for o in cartpole_demos.obs[:200]])
    np.testing.assert_array_equal(batch, singles)
    np.testing.assert_allclose(batch.sum(axis=1), 1.0)


def test_save_load_and_explain(tmp_path, cartpole_demos):
    km = KnowledgeModule.fit(Abstraction(NAMES, PAPER), cartpole_demos.obs, cartpole_demos.actions, 2,
                             action_names=("left", "right"))
    km.save(tmp_path / "k.json")
    back = KnowledgeModule.load(tmp_path / "k.json")
    np.testing.assert_array_equal(back.table, km.table)
    np.testing.assert_array_equal(back.counts, km.counts)
    rows = back.explain()
    assert sum(r["count"] for r in rows) == len(cartpole_demos)
    assert rows[0]["count"] == max(r["count"] for r in rows)
    assert set(rows[0]) == {*NAMES, "count", "P(left)", "P(right)"}
    assert rows[0]["x"] in ("Negative", "Small", "Positive")
    from suites.analysis.report import knowledge_markdown

    assert "| x | x_dot | theta | theta_dot | count | P(left) | P(right) |" in knowledge_markdown(back)
