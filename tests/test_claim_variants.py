"""The paper's claims on stand-in settings (`claims_as`): CartPole-v0 and normalised inputs."""

from suites.analysis.claims.variants import with_variants
from suites.definition.claims import load_claims
from suites.definition.registry import load_tasks

V0 = [{"name": "cartpole_v0", "task": "cartpole_v0", "claims_as": "cartpole"},
      {"name": "sparse_v0_T25", "task": "cartpole_v0", "claims_as": "sparse_T25"},
      {"name": "sparse_v0_T50", "task": "cartpole_v0", "claims_as": "sparse_T50"},
      {"name": "sparse_v0_T100", "task": "cartpole_v0", "claims_as": "sparse_T100"}]


def test_claims_on_a_task_variant_are_rescaled_copies_in_families_of_their_own():
    claims, tasks = load_claims(), load_tasks()
    out = with_variants(claims, V0, tasks)
    copies = {c.id: c for c in out[len(claims):]}
    assert out[:len(claims)] == claims
    originals = {c.id: c for c in claims}
    jump = copies["fig7@cartpole_v0-cartpole-switch-jumpstart"]
    assert jump.settings == ("cartpole_v0",) and jump.margin == originals["fig7-cartpole-switch-jumpstart"].margin * 0.4
    near = copies["fig7@cartpole_v0-cartpole-switch-near-optimal-200"]
    assert near.value == 195 and near.margin == 10  # the v1 level is its solved return 475: v0's is 195
    slopes = [c for c in copies.values() if c.kind in ("slope", "slope_difference")]
    assert slopes and all(c.settings == ("sparse_v0_T25", "sparse_v0_T50", "sparse_v0_T100") for c in slopes)
    assert {c.family for c in copies.values()} <= {"fig7@cartpole_v0", "fig8@cartpole_v0"}
    # no Catcher, FlappyBird or generalization claim has a stand-in here
    assert not any("catcher" in c.settings or "pole_length" in c.settings for c in copies.values())


def test_a_stand_in_of_the_same_task_keeps_the_margins():
    claims = load_claims()
    out = with_variants(claims, [{"name": "flappybird_obsnorm", "task": "flappybird", "claims_as": "flappybird"}],
                        load_tasks())
    copies = out[len(claims):]
    assert copies and all(c.settings == ("flappybird_obsnorm",) for c in copies)
    originals = {c.id.replace("@flappybird_obsnorm", ""): c for c in copies}
    for c in claims:
        if c.id in originals:
            assert (originals[c.id].margin, originals[c.id].value) == (c.margin, c.value)


def test_no_stand_ins_no_copies():
    claims = load_claims()
    assert with_variants(claims, [{"name": "cartpole", "task": "cartpole"}], load_tasks()) == claims
