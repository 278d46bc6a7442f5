"""Envelope files: the shipped one reads, and a bad one is refused in one line naming the file and key."""

from __future__ import annotations

from importlib import resources

import pytest

import aircraft
from aircraft.envelope import ENVELOPE_KEYS, read_envelope
from planner.errors import InputError

SHIPPED = resources.files("aircraft").joinpath("envelopes", "quadx.toml").read_text()


def test_the_shipped_envelope_reads_as_the_named_one(tmp_path):
    path = tmp_path / "copy.toml"
    path.write_text(SHIPPED)
    assert read_envelope(path) == aircraft.envelope("quadx")
    assert set(ENVELOPE_KEYS) >= {line.split("=")[0].strip() for line in SHIPPED.splitlines()
                                  if "=" in line and not line.startswith("#")}


def _replaced(key: str, value: str | None) -> str:
    lines = [line for line in SHIPPED.splitlines() if not line.startswith(f"{key} ")]
    return "\n".join(lines + ([] if value is None else [f"{key} = {value}"])) + "\n"


@pytest.mark.parametrize("key,value,needle", [
    ("max_climb_rate", None, "missing key max_climb_rate"),
    ("max_climb_rate", "-1.0", "max_climb_rate must be in (0, inf), got -1"),
    ("max_speed", "nan", "max_speed must be a finite number"),
    ("max_tilt_deg", "90.0", "max_tilt_deg must be in (0, 90), got 90"),
    ("battery_reserve", "1.0", "battery_reserve must be in [0, 1), got 1"),
    ("battery_wh", "'65'", "battery_wh must be a finite number"),
    ("max_sped", "14.0", "unknown key max_sped"),
])
def test_a_bad_envelope_is_refused_naming_the_file_and_the_key(tmp_path, key, value, needle):
    path = tmp_path / "bad.toml"
    path.write_text(_replaced(key, value))
    with pytest.raises(InputError) as err:
        read_envelope(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and needle in message and "\n" not in message


def test_an_envelope_that_is_not_toml_is_refused_in_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("max_speed = = 3\n")
    with pytest.raises(InputError, match="TOML syntax error"):
        read_envelope(path)
    with pytest.raises(InputError, match="cannot read the envelope file"):
        read_envelope(tmp_path / "missing.toml")


def test_the_defaulted_keys_may_be_left_out(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(_replaced("max_saturation_s", None).replace("battery_reserve = 0.2", ""))
    env = read_envelope(path)
    assert env.max_saturation_s == aircraft.Envelope.max_saturation_s
    assert env.battery_reserve == aircraft.Envelope.battery_reserve
