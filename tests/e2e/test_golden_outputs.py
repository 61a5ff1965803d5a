"""The redesigned, streaming core computes what main computed before it (tests/golden/main/, made by
main at 79f8bdd): summary.csv and weights.json byte for byte, config.yaml and the log's spec equal but
for keys added since, every message main's log.mcap had (topic, schema, stamp, bytes; the step and
weights messages, protobuf since 0.3, as the JSON their values made then: topic_digests), and the export
byte for byte but for columns added since; for PID, SNA-PID, SNPD, MNPD, Pinocchio and the six
disturbance models main had (measurement noise, floor, actuator, delay in steps, saturation, joint limits),
run whole or in blocks of 7 steps. The models and timing added since (base_frame, jacobian_error, per-joint
lags, delays in seconds, a logged timing and trajectory) are held by tests/golden/since/, below."""

import csv
import hashlib
import io
import json
from pathlib import Path

import json_era
import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from typer.testing import CliRunner

from neuralpd.cli import app
from neuralpd.log.reader import read_metadata
from neuralpd.log.schema import LIMITS_TOPIC, STEP_TOPIC, WEIGHTS_TOPIC
from neuralpd.pipeline.experiment import simulate_spec
from neuralpd.spec.load import load_spec

GOLDEN = Path(__file__).parents[1] / "golden"
MAIN = GOLDEN / "main"
EXPORT_SHA256 = {name: files["export.csv"] for name, files in json.loads((GOLDEN / "sha256.json").read_text()).items()}
TOPICS_SHA256 = json.loads((GOLDEN / "topics.sha256.json").read_text())
ADDED_KEYS = [
    ("output", "max_log_bytes"),
    (None, "timing"),
    ("controller", "feedforward"),
    (None, "metrics"),
]  # spec keys added since main
ADDED_COLUMNS = {"e_x", "e_y", "e_z"}  # export columns added since main


ADDED_MODEL_KEYS = {"delay": ("seconds",)}  # disturbance keys added since main


ADDED_ROWS = ("effort", "u_tv", "steady_rms", "qdot_peak_ratio", "limited_frac")  # summary.csv rows added since


def same_bytes(file: str, new: bytes, held: bytes) -> bool:
    """The file byte for byte; summary.csv's rows held byte for byte, followed by the rows added since."""
    if file != "summary.csv":
        return new == held
    old_lines, new_lines = held.splitlines(keepends=True), new.splitlines(keepends=True)
    added = [line.split(b",")[0].decode() for line in new_lines[len(old_lines) :]]
    return new_lines[: len(old_lines)] == old_lines and tuple(added) == ADDED_ROWS


def without_added_keys(config: dict) -> dict:
    for section, key in ADDED_KEYS:
        (config if section is None else config.get(section, {})).pop(key, None)
    for model in config.get("disturbance", []):
        for key in ADDED_MODEL_KEYS.get(model["kind"], ()):
            model.pop(key, None)
    return config


def main_export(text: str) -> bytes:
    rows = list(csv.reader(io.StringIO(text)))
    keep = [i for i, c in enumerate(rows[0]) if c not in ADDED_COLUMNS]
    return "".join(",".join(r[i] for i in keep) + "\n" for r in rows).encode()


def topic_digests(path: Path) -> dict[str, str]:
    """sha256 per topic of every message's schema, stamp and bytes. The step and weights messages are
    protobuf since 0.3: they are decoded by mcap_protobuf's own decoder and hashed as the JSON text and
    schema 0.2 wrote for the same numbers, so a digest held since then still says the values are equal."""
    per_topic = {}
    decoders = DecoderFactory()
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=False):
            h = per_topic.setdefault(channel.topic, hashlib.sha256())
            data, schema_data = m.data, schema.data
            if schema.encoding == "protobuf":
                message = decoders.decoder_for("protobuf", schema)(m.data)
                if schema.name == "neuralpd.Step":
                    disturbed = "qdot_applied" in message.DESCRIPTOR.fields_by_name
                    data, schema_data = (
                        json_era.step_json(message, disturbed),
                        json_era.step_schema_bytes(len(message.q), disturbed),
                    )
                else:
                    data, schema_data = json_era.weights_json(message), json_era.weights_schema_bytes(len(message.x))
            h.update(schema.name.encode() + b"\0" + schema_data + b"\0" + str(m.log_time).encode() + b"\0" + data)
    return {t: h.hexdigest() for t, h in per_topic.items()}


@pytest.mark.parametrize("name", sorted(EXPORT_SHA256))
@pytest.mark.parametrize("block_steps", [20_000, 7])
def test_outputs_equal_main(tmp_path, name, block_steps):
    out = tmp_path / name
    result = CliRunner().invoke(
        app, ["run", str(GOLDEN / f"{name}.yaml"), "--out", str(out), "--block-steps", str(block_steps)]
    )
    assert result.exit_code == 0, result.output
    for file in ("summary.csv", "weights.json"):
        assert (out / file).exists() == (MAIN / name / file).exists()
        if (out / file).exists():
            assert same_bytes(file, (out / file).read_bytes(), (MAIN / name / file).read_bytes()), file
    main_config = yaml.safe_load((MAIN / name / "config.yaml").read_text())
    assert without_added_keys(yaml.safe_load((out / "config.yaml").read_text())) == main_config
    logged = yaml.safe_load(read_metadata(out / "log.mcap")["neuralpd.spec"]["yaml"])
    assert without_added_keys(logged) == main_config
    digests = topic_digests(out / "log.mcap")
    assert {t: digests.get(t) for t in TOPICS_SHA256[name]} == TOPICS_SHA256[name]
    export = CliRunner().invoke(app, ["export", str(out)])
    assert export.exit_code == 0
    assert hashlib.sha256(main_export(export.stdout)).hexdigest() == EXPORT_SHA256[name]


@pytest.mark.parametrize(
    "name,path", [("snpd-disturbed", "compiled"), ("snpd-disturbed", "python"), ("mnpd-circle", "compiled")]
)
def test_blocks_of_any_size_give_the_same_run(name, path):
    spec = load_spec(GOLDEN / f"{name}.yaml")
    whole = simulate_spec(spec, path=path)
    blocked = simulate_spec(spec, path=path, block_steps=7)
    assert blocked.steps == whole.steps
    for field in whole.keys():
        np.testing.assert_array_equal(getattr(blocked, field), getattr(whole, field), err_msg=field)


# --- outputs held since main: the models and timing found in the real logs (made at 0.2.0 before the
# registry and loop changes of that round; NEURALPD_GOLDEN_WRITE=1 rewrites them, on purpose only) ---

SINCE = GOLDEN / "since"
SINCE_FILES = ("summary.csv", "weights.json")
SINCE_TOPICS = (STEP_TOPIC, WEIGHTS_TOPIC, LIMITS_TOPIC)


def _since_args(name: str) -> list[str]:
    """The run's --set lines: the authors' npd/Prueba_4 wherever the logs are on this machine."""
    from neuralpd.realrobot.logs import logs_root

    if "PRUEBA_4" not in (SINCE / f"{name}.yaml").read_text():
        return []
    from conftest import require_shared_data

    require_shared_data(logs_root())
    log = logs_root() / "Experimental results" / "npd" / "Prueba_4"
    return ["--set", f"timing.path={log}", "--set", f"trajectory.path={log}"]


@pytest.mark.parametrize("name", sorted(p.stem for p in SINCE.glob("*.yaml")))
@pytest.mark.parametrize("block_steps", [20_000, 7])
def test_outputs_equal_those_held_since_main(tmp_path, name, block_steps):
    import os

    out = tmp_path / name
    result = CliRunner().invoke(
        app,
        ["run", str(SINCE / f"{name}.yaml"), *_since_args(name), "--out", str(out), "--block-steps", str(block_steps)],
    )
    assert result.exit_code == 0, result.output
    held = SINCE / name
    digests = {t: d for t, d in topic_digests(out / "log.mcap").items() if t in SINCE_TOPICS}
    if os.environ.get("NEURALPD_GOLDEN_WRITE") == "1" and block_steps == 20_000:
        held.mkdir(exist_ok=True)
        for file in SINCE_FILES:
            if (out / file).exists():
                (held / file).write_bytes((out / file).read_bytes())
        (held / "topics.sha256.json").write_text(json.dumps(digests, indent=1, sort_keys=True) + "\n")
    for file in SINCE_FILES:
        assert (out / file).exists() == (held / file).exists(), file
        if (out / file).exists():
            assert same_bytes(file, (out / file).read_bytes(), (held / file).read_bytes()), file
    assert digests == json.loads((held / "topics.sha256.json").read_text())
