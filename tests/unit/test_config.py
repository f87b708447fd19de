"""Typed configs: validated at load; unknown keys and wrong types are errors naming
the key; the CLI turns them into exit code 2 and writes nothing."""

from __future__ import annotations

from pathlib import Path

import pytest
import tomli_w

from pipeline.cli import main
from pipeline.config import ConfigError, PipelineConfig, load_config
from pipeline.errors import EXIT_USAGE

ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_defaults_round_trip_through_toml(tmp_path: Path) -> None:
    d = PipelineConfig.default()
    p = tmp_path / "d.toml"
    p.write_text(tomli_w.dumps(d.as_dict()), encoding="utf-8")
    c = load_config(p)
    assert c == d
    assert c.hash() == d.hash()


def test_the_committed_config_is_the_defaults() -> None:
    assert load_config(ROOT / "configs" / "pipeline.toml").hash() == PipelineConfig.default().hash()


def test_values_are_converted_and_kept(tmp_path: Path) -> None:
    c = load_config(
        write(
            tmp_path,
            "[reconstruct]\nchain_lowpass_hz = 25\n[identify]\nband_hz = [1, 15.5]\n"
            '[sweep]\norders = [3]\n[resimulate]\nfeedback = "ideal"\n',
        )
    )
    assert c.reconstruct.chain_lowpass_hz == 25.0
    assert isinstance(c.reconstruct.chain_lowpass_hz, float)  # an integer for a number is fine
    assert c.identify.band_hz == (1.0, 15.5)
    assert c.sweep.orders == (3,)
    assert c.resimulate.feedback == "ideal"
    assert c.hash("reconstruct") != PipelineConfig.default().hash("reconstruct")
    assert c.hash("ingest") == PipelineConfig.default().hash("ingest")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[reconstrct]\n", r"unknown table \[reconstrct\] \(did you mean 'reconstruct'\?\)"),
        ("[reconstruct]\nchain_lowpas_hz = 3\n", r"\[reconstruct\]: unknown key 'chain_lowpas_hz'"),
        (
            '[reconstruct]\nchain_lowpass_hz = "abc"\n',
            r"\[reconstruct\] chain_lowpass_hz: expected a number, got 'abc'",
        ),
        ("[identify]\nn_bootstrap = 2.5\n", r"\[identify\] n_bootstrap: expected an integer"),
        ("[identify]\nn_bootstrap = true\n", r"\[identify\] n_bootstrap: expected an integer"),
        ("[report]\nrerun = 1\n", r"\[report\] rerun: expected true or false, got 1"),
        ("[identify]\nband_hz = [1.0]\n", r"\[identify\] band_hz: expected 2 values, got 1"),
        ("[sweep]\norders = [1, 'x']\n", r"\[sweep\] orders\[1\]: expected an integer"),
        ('[resimulate]\nfeedback = "perfect"\n', r"\[resimulate\] feedback: expected one of"),
        ('[sweep]\nlaws = ["pid"]\n', r"\[sweep\]: laws: unknown law 'pid'"),
        ("ingest = 3\n", r"\[ingest\] must be a table"),
        ("[ingest\n", r"not valid TOML"),
    ],
)
def test_bad_configs_name_the_key(tmp_path: Path, text: str, match: str) -> None:
    p = write(tmp_path, text)
    with pytest.raises(ConfigError, match=match) as info:
        load_config(p)
    assert str(p) in str(info.value)  # and the file


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"config file not found: .*nope\.toml"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(tmp_path)  # a folder


def test_cli_exits_2_on_a_bad_config_and_writes_nothing(
    tmp_path: Path, committed_day: Path
) -> None:
    p = write(tmp_path, "[reconstruct]\nchain_lowpas_hz = 3\n")
    out = tmp_path / "out"
    assert main(["run", str(committed_day), "--out", str(out), "--config", str(p)]) == EXIT_USAGE
    assert not out.exists()
    assert main(["sweep", str(committed_day), "--out", str(out), "--config", str(p)]) == EXIT_USAGE
    assert not out.exists()
