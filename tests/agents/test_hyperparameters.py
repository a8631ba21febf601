"""Config YAML files: anything but a mapping of known sections is a one-line ValueError naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.sb3_ppo import PPOConfig


@pytest.mark.parametrize(("text", "message"), [
    ("ppo: {gamma: [0.9\n", r"not valid YAML \(line 2\)"),
    ("ppo:\n  gamma: 0.9\n gae_lambda: 0.9\n", r"not valid YAML \(line 3\)"),
    ("ppo: !!python/object/apply:os.system ['touch pwned']\n", "not valid YAML.*python/object/apply"),
    ("!!python/name:os.system\n", "not valid YAML"),
    ("[" * 10_000 + "]" * 10_000, "nested too deeply|not valid YAML"),
    ("- 1\n- 2\n", "must be a mapping of sections"),
])
@pytest.mark.parametrize("cls", [PPOLSTMConfig, PPOConfig])
def test_bad_yaml_is_a_value_error_naming_the_file(tmp_path: Path, text: str, message: str, cls: type,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message) as info:
        cls.from_yaml(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)
    assert not (tmp_path / "pwned").exists()


def test_a_directory_or_device_as_config_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="is a directory"):
        PPOLSTMConfig.from_yaml(tmp_path)
    with pytest.raises(ValueError, match="is a device"):
        PPOLSTMConfig.from_yaml("/dev/zero")
