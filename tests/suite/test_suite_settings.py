"""The suite file: the paper's setting names, selection by group / name / seed, clear errors."""

import pytest
import yaml

from sb3_foraging.suite.settings import load_suite, parse_setting_name


def test_setting_names_follow_the_paper():
    assert parse_setting_name("ScoreG-P15-Ring-XP+SP") == {
        "game": "ScoreG", "n_agents": 15, "network": "ring", "regime": "xpsp", "variant": None}
    assert parse_setting_name("ScoreG-P3-FC-XP-InvNoCom")["variant"] == "InvNoCom"
    assert parse_setting_name("TemporalG-P3-Clq-XP")["network"] == "clq"


@pytest.mark.parametrize("name, words", [
    ("ScoreG-3-FC-XP", "[game]-P[n]-[network]-[regime]"),
    ("ScoreG-P3-Star-XP", "unknown network 'Star'"),
    ("ScoreG-P3-FC-SP", "[game]-P[n]-[network]-[regime]"),
    ("ScoreG-P1-Ring-XP", "P1 is too small"),
])
def test_bad_setting_names_are_named(name, words):
    with pytest.raises(ValueError, match=None) as info:
        parse_setting_name(name)
    assert words in str(info.value) and name in str(info.value)


def test_the_paper_suite_has_its_groups():
    suite = load_suite()
    assert suite.groups["table1"] == ("ScoreG-P2-FC-XP", "ScoreG-P2-FC-XP+SP", "ScoreG-P3-FC-XP")
    sizes = {suite.settings[n].n_agents for n in suite.groups["popsize"]}
    assert sizes == {2, 3, 6, 9, 12, 15}
    networks = {(suite.settings[n].network, suite.settings[n].regime) for n in suite.groups["networks"]}
    assert networks == {(net, r) for net in ("ring", "clq", "ws", "lrc", "fc") for r in ("xp", "xpsp")}
    for group in ("temporal", "implicit", "ablations"):
        assert suite.groups[group]
    p3 = suite.settings["ScoreG-P3-FC-XP"]
    assert p3.paper["cross_sr"] == [0.977, 0.007] and p3.seeds == (0, 1, 2)
    assert suite.settings["ScoreG-P3-FC-XP-VisNoCom"].env_kwargs == {"talk": False, "partner_visible": True}
    # defaults merge under each setting's own keys, one level deep
    temporal = suite.settings["TemporalG-P3-FC-XP"]
    assert temporal.env_id == "TemporalG-v0" and temporal.budget == 17_000_000
    assert temporal.evaluation["n_episodes"] == 1000 and temporal.evaluation["decoding"] is True
    grid8 = suite.settings["TemporalG-P3-FC-XP-Grid8VisNoCom"]
    assert grid8.env_kwargs == {"talk": False, "partner_visible": True, "grid_size": 8, "max_steps": 40}


def test_select_by_group_name_and_seeds():
    suite = load_suite()
    runs = suite.select(["table1"])
    assert [(r.setting.name, r.seed) for r in runs][:4] == [
        ("ScoreG-P2-FC-XP", 0), ("ScoreG-P2-FC-XP", 1), ("ScoreG-P2-FC-XP", 2), ("ScoreG-P2-FC-XP+SP", 0)]
    assert len(runs) == 9
    both = suite.select(["table1", "ablations"], seeds=[5])  # ScoreG-P3-FC-XP is in both: once
    assert [r.setting.name for r in both].count("ScoreG-P3-FC-XP") == 1 and {r.seed for r in both} == {5}
    assert [r.key for r in suite.select(only=["ScoreG-P15-Ring-XP"], seeds=[1])] == [("ScoreG-P15-Ring-XP", 1)]
    assert runs[0].folder("out").endswith("runs/ScoreG-P2-FC-XP/seed0")
    with pytest.raises(ValueError, match="unknown group 'tabel1'"):
        suite.select(["tabel1"])
    with pytest.raises(ValueError, match="unknown setting 'ScoreG-P4-FC-XP'"):
        suite.select(only=["ScoreG-P4-FC-XP"])
    # NAME:SEED picks one setting's seeds; the others keep --seeds (or their own)
    picked = suite.select(only=["TemporalG-P3-FC-XP:0", "ScoreG-P3-FC-XP:2,1,2"], seeds=[7])
    assert [r.key for r in picked] == [("ScoreG-P3-FC-XP", 2), ("ScoreG-P3-FC-XP", 1), ("TemporalG-P3-FC-XP", 0)]
    assert [r.key for r in suite.select(only=["ScoreG-P3-FC-XP:1", "ScoreG-P2-FC-XP"], seeds=[7])] == [
        ("ScoreG-P2-FC-XP", 7), ("ScoreG-P3-FC-XP", 1)]
    with pytest.raises(ValueError, match="bad seeds in 'ScoreG-P3-FC-XP:one'"):
        suite.select(only=["ScoreG-P3-FC-XP:one"])


def _write(tmp_path, data):
    path = tmp_path / "suite.yml"
    path.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data, encoding="utf-8")
    return str(path)


def test_a_settings_dicts_merge_over_the_defaults_one_level_deep(tmp_path):
    suite = load_suite(_write(tmp_path, {
        "defaults": {"budget": 10, "evaluation": {"n_episodes": 1000, "decoding": True},
                     "env_kwargs": {"own_message": True}},
        "settings": {"ScoreG-P2-FC-XP": {"evaluation": {"n_episodes": 50}, "env_kwargs": {"talk": False}},
                     "ScoreG-P3-FC-XP": {}}}))
    mine, plain = suite.settings["ScoreG-P2-FC-XP"], suite.settings["ScoreG-P3-FC-XP"]
    assert mine.evaluation == {"n_episodes": 50, "decoding": True}
    assert mine.env_kwargs == {"own_message": True, "talk": False}
    assert plain.evaluation == {"n_episodes": 1000, "decoding": True} and plain.budget == 10
    # a reading at stop_cross_sr is confirmed on 1000 more episodes per pair unless a setting says otherwise
    assert plain.confirm_episodes == 1000 and plain.confirm_margin == 0.03
    assert load_suite(_write(tmp_path, {"defaults": {"budget": 10, "confirm_episodes": 0},
                                        "settings": {"ScoreG-P3-FC-XP": {}}})).settings["ScoreG-P3-FC-XP"].confirm_episodes == 0


@pytest.mark.parametrize("data, words", [
    ({"settings": {"ScoreG-P2-FC-XP": {"budjet": 5}}}, "unknown key(s) ['budjet']"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"seeds": "0 1"}}}, "seeds='0 1'"),
    ({"settings": {"ScoreG-P2-FC-XP": {"budget": -3}}}, "budget=-3"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"ablation": "zero"}]}}},
     "unknown key(s) ['ablation']"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"message_ablation": "silent"}]}}},
     "message_ablation must be None or one of ['zero', 'noise', 'silence'], got 'silent'"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"score_split": "easy"}]}}},
     "score_split must be one of ['hard', 'test', 'train'], got 'easy'"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"partner_visible": "yes"}]}}},
     "partner_visible must be a bool or None, got 'yes'"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"score_split": None}]}}},
     "score_split is null"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"conditions": [{"message_ablation": "none"}]}}},
     "this is the default evaluation"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"rounds": "async"}}}, "rounds='async'"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"confirm_episodes": -1}}}, "confirm_episodes=-1"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {"confirm_margin": 1.5}}}, "confirm_margin=1.5"),
    ({"defaults": {"budget": 10}, "settings": {"FooG-P2-FC-XP": {}}}, "unknown game 'FooG'"),
    ({"defaults": {"budget": 10}, "settings": {"ScoreG-P2-FC-XP": {}}, "groups": {"g": ["ScoreG-P9-FC-XP"]}},
     "group 'g' names unknown setting(s) ['ScoreG-P9-FC-XP']"),
    ("settings: [unclosed", "is not valid YAML"),
])
def test_bad_suite_files_name_the_bad_value(tmp_path, data, words):
    with pytest.raises(ValueError) as info:
        load_suite(_write(tmp_path, data))
    assert words in str(info.value)
