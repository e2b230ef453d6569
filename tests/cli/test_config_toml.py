"""TOML config: loading, errors naming file/line/key, precedence, round trip."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdi_replay.config import Settings, load_config, settings_from, to_toml
from fdi_replay.errors import ConfigError, UsageError


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "run.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_keys_use_option_names(tmp_path: Path) -> None:
    p = _write(
        tmp_path,
        'scheme = "all"\nK = [50, 40]\ngamma = 0.02\nposition-topic = "/js"\n'
        'calibrate = "0:2"\njoint_map = { joint1 = "shoulder" }\nformat = "html,json"\n'
        "[detect]\nwindow_s = 0.01\n[observer]\nT_fd = 0.001\n",
    )
    cfg = load_config(p)
    s = settings_from(cfg, {})
    assert s.scheme == ("nominal", "adaptive", "adapt-detect")
    assert s.K == (50.0, 40.0)
    assert s.gamma == (0.02,)
    assert s.position_topic == "/js"
    assert s.calibrate == (0.0, 2.0)
    assert s.joint_map == {"joint1": "shoulder"}
    assert s.formats == ("html", "json")
    assert s.stages == {"detect": {"window_s": 0.01}, "observer": {"T_fd": 0.001}}


def test_command_line_wins(tmp_path: Path) -> None:
    p = _write(tmp_path, 'K = 30\nscheme = "nominal"\n[detect]\nwindow_s = 0.01\n')
    s = settings_from(load_config(p), {"K": (70.0,), "stages": {"detect": {"blank_s": 0.2}}})
    assert s.K == (70.0,)
    assert s.scheme == ("nominal",)
    assert s.stages["detect"] == {"window_s": 0.01, "blank_s": 0.2}


def test_syntax_error_names_file_line_and_key(tmp_path: Path) -> None:
    p = _write(tmp_path, 'scheme = "nominal"\n\nK = = 3\n')
    with pytest.raises(ConfigError) as err:
        load_config(p)
    msg = str(err.value)
    assert str(p) in msg and "line 3" in msg and "'K'" in msg
    assert "\n" not in msg


def test_bad_value_names_line_and_key(tmp_path: Path) -> None:
    p = _write(tmp_path, '# comment\nrobot = "pendubot"\ngamma = "fast"\n')
    with pytest.raises(ConfigError, match=r"run\.toml: line 3, key 'gamma': expected a number"):
        load_config(p)


def test_unknown_key_is_named_with_a_suggestion(tmp_path: Path) -> None:
    p = _write(tmp_path, 'schme = "nominal"\n')
    with pytest.raises(
        ConfigError, match=r"line 1, key 'schme': unknown setting; did you mean 'scheme'"
    ):
        load_config(p)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "nope.toml")


@pytest.mark.parametrize(
    ("given", "match"),
    [
        ({"K": (-1.0,)}, "--K must be > 0"),
        ({"gamma": (-0.01,)}, "--gamma must be >= 0"),
        ({"threshold": (0.0,)}, "--threshold must be > 0"),
        ({"start": 3.0, "end": 1.0}, "--start 3 s is not before --end 1 s"),
        ({"calibrate": (2.0, 1.0)}, "--calibrate"),
        ({"rate": 0.0}, "--rate must be a positive"),
    ],
)
def test_out_of_range_values_are_usage_errors(given: dict[str, object], match: str) -> None:
    with pytest.raises(UsageError, match=match):
        settings_from({}, given)


def test_effective_settings_round_trip_through_toml(tmp_path: Path) -> None:
    s = Settings(
        scheme=("nominal", "adapt-detect"),
        K=(50.0, 25.0),
        gamma=(0.01,),
        calibrate=(0.0, 2.0),
        position_topic='/we"ird\\topic',
        joint_map={"joint1": "shoulder joint"},
        start=0.5,
        stages={"detect": {"window_s": 0.02, "mode": {"joint1": "fixed"}}},
    )
    d = s.to_dict()
    text = to_toml(d, header="repeat me")
    p = _write(tmp_path, text)
    again = settings_from(load_config(p), {})
    assert again == s


def test_settings_from_a_mapping_resolve_paths_against_base(tmp_path: Path) -> None:
    from fdi_replay.config import settings_from_mapping

    (tmp_path / "arm.toml").write_text("", encoding="utf-8")
    s = settings_from_mapping(
        {"scheme": ["nominal"], "truth": "x.truth.json", "robot": "arm.toml", "K": 40},
        source="case.expected.json",
        base=tmp_path,
    )
    assert s.truth == str(tmp_path / "x.truth.json")
    assert s.robot == str(tmp_path / "arm.toml")
    assert s.K == (40.0,)
    assert settings_from_mapping({"robot": "pendubot"}, base=tmp_path).robot == "pendubot"
    with pytest.raises(ConfigError, match=r"case\.expected\.json: key 'Kp': unknown setting"):
        settings_from_mapping({"Kp": 1}, source="case.expected.json")
