import textwrap

import pytest

from suites.definition.registry import DefinitionError, list_suites, load_methods, load_suite, load_tasks

GOOD = """
description = "test"
seeds = 2
methods = ["ppo", "rlbnk_switch"]
[[settings]]
name = "cartpole"
task = "cartpole"
episodes = 10
"""


def write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def error_of(fn, *args):
    with pytest.raises(DefinitionError) as info:
        fn(*args)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_shipped_definitions_load():
    assert "normal" in list_suites()
    for name in list_suites():
        suite = load_suite(name)
        assert suite.settings and suite.methods
    assert {"ppo", "rlbnk_switch", "rlbnk_concat", "expert", "knowledge"} <= set(load_methods())
    assert "cartpole" in load_tasks()


def test_good_custom_suite(tmp_path):
    suite = load_suite("s", write(tmp_path, GOOD))
    assert suite.seeds == 2 and suite.settings[0].physics == {"pole_length": 1.0, "cart_mass": 1.0}


@pytest.mark.parametrize("old,new,expect", [
    ('task = "cartpole"', 'task = "cartpol"', ["settings[0].task", "'cartpol'", "allowed: cartpole"]),
    ('"rlbnk_switch"]', '"rlbnk_swtich"]', ["methods[1]", "unknown method", "allowed:"]),
    ("episodes = 10", "episodes = -3", ["settings[0].episodes", ">= 1"]),
    ("episodes = 10", "episodes = 2.5", ["settings[0].episodes", "integer"]),
    ("seeds = 2", "seeds = 2\nseed = 3", ["'seed'", "unknown field", "allowed: description, seeds"]),
    ('name = "cartpole"\n', "", ["settings[0].name", "required"]),
    ("episodes = 10", 'episodes = 10\nphysics = { pole_lenght = 3.0 }', ["settings[0].physics.pole_lenght",
                                                                        "allowed: pole_length, cart_mass, pole_mass, "
                                                                        "gravity, force_mag, tau"]),
    ("episodes = 10", "episodes = 10\nphysics = { gravity = inf }", ["settings[0].physics.gravity",
                                                                     "positive finite number"]),
    ("episodes = 10", "episodes = 10\nphysics = { tau = 0.0 }", ["settings[0].physics.tau", ">= 1e-06"]),
    ('methods = ["ppo", "rlbnk_switch"]', 'methods = ["ppo", "ppo"]', ["methods", "twice"]),
])
def test_bad_suite_definitions_name_file_field_and_allowed_values(tmp_path, old, new, expect):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new))
    msg = error_of(load_suite, "s", path)
    assert str(path) in msg
    for part in expect:
        assert part in msg, msg


def test_invalid_toml_and_unknown_suite(tmp_path):
    path = write(tmp_path, "seeds = = 3")
    assert "not valid TOML" in error_of(load_suite, "s", path)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe bad")
    assert "not UTF-8 text (byte 0" in error_of(load_suite, "s", binary)
    msg = error_of(load_suite, "nosuchsuite")
    assert "unknown suite 'nosuchsuite'" in msg and "normal" in msg


def test_bad_method_definitions(tmp_path):
    path = write(tmp_path, '[m]\nlearner = "ppo"\nguide = "swich"\n', "methods.toml")
    assert "m.guide" in error_of(load_methods, path) and "allowed: none, switch, concat" in error_of(load_methods, path)
    path = write(tmp_path, '[m]\nlearner = "ppo"\nparams = { lr = "fast" }\n', "methods.toml")
    assert "m.params.lr" in error_of(load_methods, path)
    path = write(tmp_path, '[m]\nlearner = "ppo"\nparams = { lr = -0.1 }\n', "methods.toml")
    assert "m.params" in error_of(load_methods, path) and "lr = -0.1 is out of range" in error_of(load_methods, path)
    path = write(tmp_path, '[m]\nlearner = "ppo"\nparams = { timeout = "never" }\n', "methods.toml")
    assert "timeout" in error_of(load_methods, path)
    path = write(tmp_path, '[m]\nlearner = "expert"\nguide = "switch"\n', "methods.toml")
    assert "only the ppo learner" in error_of(load_methods, path)
    path = write(tmp_path, '[m]\nlearner = "ppo"\nknowledge = { estimator = "bayes" }\n', "methods.toml")
    assert "allowed: mle, bdeu" in error_of(load_methods, path)


def test_bad_task_definition(tmp_path):
    from suites.definition.registry import CONFIG_DIR

    good = (CONFIG_DIR / "tasks.toml").read_text()
    path = write(tmp_path, good.replace("theta_dot = 0.0\n", ""), "tasks.toml")
    assert "paper_thresholds" in error_of(load_tasks, path)
