"""The JSON Schema of mission and sweep files (`dfswarm schema`) agrees with the loaders.

Checked with validators this project did not write: check-jsonschema (which reads TOML) and
taplo's CLI (the Even Better TOML engine, through a `#:schema` line as the docs tell editors
to use it). Every bundled scenario passes; files that `dfswarm validate` (or the sweep loader)
refuses for a wrong key, a wrong type or a bound are refused by the schema too.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from dfswarm.apps.cli import main
from dfswarm.apps.sweep_spec import MODES, TOP_KEYS, SweepError, load_sweep
from dfswarm.mission.load import ScenarioError, bundled_path, bundled_scenarios, load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = bundled_path("example").read_text(encoding="utf-8")
SWEEP = (ROOT / "docs" / "sweeps" / "fig4a_beta.toml").read_text(encoding="utf-8")


def _tool(name: str) -> str:
    exe = shutil.which(name) or shutil.which(name, path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip(f"{name} is not installed (pip install -e '.[docs]')")
    return exe


@pytest.fixture(scope="module")
def schemas(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("schema")
    out = {}
    for kind, args in (("mission", []), ("sweep", ["--sweep"])):
        path = d / f"{kind}.schema.json"
        res = CliRunner().invoke(main, ["schema", *args, "--out", str(path)])
        assert res.exit_code == 0, res.output
        out[kind] = path
    return out


def _check_jsonschema(schema: Path, files: list[Path]) -> dict[str, list[str]]:
    """File name -> the validator's error messages (empty: valid)."""
    res = subprocess.run(
        [_tool("check-jsonschema"), "-o", "json", "--schemafile", str(schema), *map(str, files)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    report = json.loads(res.stdout)
    assert not report.get("parse_errors"), report  # absent when every file is valid
    errors: dict[str, list[str]] = {str(f): [] for f in files}
    for err in report.get("errors", []):
        errors[err["filename"]].append(f"{err['path']}: {err['message']}")
    assert (res.returncode == 0) == (not any(errors.values())), res.stderr
    return errors


# --------------------------------------------------------------------------- the command
def test_schema_command_prints_json_schema_and_writes_the_same_file(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    printed = CliRunner().invoke(main, ["schema"])
    assert printed.exit_code == 0
    schema = json.loads(printed.output)
    jsonschema.Draft202012Validator.check_schema(schema)  # a well-formed schema
    assert schema["$schema"].endswith("draft/2020-12/schema")
    assert set(schema["required"]) == {"domain", "footprints", "agents"}
    assert schema["additionalProperties"] is False
    out = tmp_path / "sub" / "mission.schema.json"
    written = CliRunner().invoke(main, ["schema", "--out", str(out)])
    assert written.exit_code == 0 and str(out) in written.output
    assert out.read_text(encoding="utf-8") == printed.output
    sweep = json.loads(CliRunner().invoke(main, ["schema", "--sweep"]).output)
    jsonschema.Draft202012Validator.check_schema(sweep)
    assert set(sweep["properties"]) == set(TOP_KEYS)  # the loader's own key list
    assert sweep["properties"]["mode"]["enum"] == list(MODES)


def test_schema_out_to_a_directory_is_bad_input(tmp_path):
    res = CliRunner().invoke(main, ["schema", "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert res.output.startswith("error: ") and "is a directory" in res.output
    assert res.output.count("\n") == 1


def test_controller_defaults_are_the_laws_own():
    from dfswarm.mission.schema import mission_json_schema
    from dfswarm.sim.laws import PotentialLaw, SwitchingLaw, make_law

    props = mission_json_schema()["$defs"]["ControllerSpec"]["properties"]
    assert props["law"]["default"] == "switching"
    assert props["beta"]["default"] == PotentialLaw().beta == 10.0
    law = make_law(props["law"]["default"])  # what a file that names no gain gets
    assert isinstance(law, SwitchingLaw)
    assert law.gains()["gamma"] == props["gamma"]["default"]
    assert law.gains()["cruise_speed"] == props["cruise_speed"]["default"]


# --------------------------------------------------------------------------- accepted
def test_every_bundled_scenario_and_example_passes_check_jsonschema(schemas):
    extra = sorted((ROOT / "docs" / "reference" / "examples").glob("*.toml"))
    for f in extra:
        load_scenario(f)  # the reference's extra examples are valid missions too
    files = [bundled_path(n) for n in bundled_scenarios()] + extra
    errors = _check_jsonschema(schemas["mission"], files)
    assert not any(errors.values()), errors
    sweeps = sorted((ROOT / "docs" / "sweeps").glob("*.toml"))
    assert sweeps
    assert not any(_check_jsonschema(schemas["sweep"], sweeps).values())


# --------------------------------------------------------------------------- refused
def _edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


# (name, the file): each is refused by `dfswarm validate` for a wrong key, type or bound
BAD_MISSIONS = {
    "unknown top-level key": "colour = 'red'\n" + EXAMPLE,
    "misspelt key in a table": _edit(EXAMPLE, "spacing = 0.1", "spacin = 0.1"),
    "string for a number": _edit(EXAMPLE, "spacing = 0.1", 'spacing = "0.1"'),
    "boolean for a number": _edit(EXAMPLE, "duration = 40.0", "duration = true"),
    "negative spacing": _edit(EXAMPLE, "spacing = 0.1", "spacing = -0.1"),
    "zero sigma": _edit(EXAMPLE, "sigma = 1.0", "sigma = 0.0"),
    "a point of three numbers": _edit(EXAMPLE, "center = [4.0, -4.0]", "center = [4.0, -4.0, 1.0]"),
    "unknown law": _edit(EXAMPLE, 'law = "switching"', 'law = "teleport"'),
    "unknown shape": _edit(EXAMPLE, 'shape = "gaussian"', 'shape = "cone"'),
    "a key the shape does not take": _edit(EXAMPLE, "sigma = 1.0", "sigma = 1.0\nedge = 0.3"),
    "a shape's required key missing": _edit(EXAMPLE, "sigma = 1.0\n", ""),
    "no agents": re.sub(r"\[\[agents\]\].*?(?=\[\[targets\]\])", "", EXAMPLE, flags=re.S),
    "a required key missing": _edit(EXAMPLE, "positions = [[-8.0, -8.0], [8.0, -9.0]]\n", ""),
    "an integer key given a string": EXAMPLE + "record_every = 'often'\n",
    "a probability above 1": EXAMPLE + "\n[communication]\nknowledge = 'gossip'\nloss = 1.5\n",
    "a unicycle without its turn rate": _edit(
        EXAMPLE, "max_speed = 2.0\n", "\n[agents.vehicle]\nmodel = 'unicycle'\nmax_speed = 2.0\n"
    ),
    "a table given a number": "simulation = 3\n" + EXAMPLE[: EXAMPLE.index("[simulation]")],
}


def test_files_validate_refuses_are_refused_by_check_jsonschema(schemas, tmp_path):
    files = []
    for i, (what, text) in enumerate(BAD_MISSIONS.items()):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(text, encoding="utf-8")
        with pytest.raises(ScenarioError):  # dfswarm validate: exit 2, one line
            load_scenario(path)
        files.append((what, path))
    errors = _check_jsonschema(schemas["mission"], [p for _, p in files])
    missed = [what for what, p in files if not errors[str(p)]]
    assert not missed, f"the schema accepts what validate refuses: {missed}"


def test_the_cli_refuses_them_with_exit_status_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BAD_MISSIONS["string for a number"], encoding="utf-8")
    res = CliRunner().invoke(main, ["validate", str(path)])
    assert res.exit_code == 2
    assert res.output == f"error: {path}: domain.spacing: expected a number (got '0.1')\n"


BAD_SWEEPS = {
    "unknown top-level key": SWEEP + "repeat = 2\n",
    "unknown mode": _edit(SWEEP, 'base = "fig4a"', 'base = "fig4a"\nmode = "diagonal"'),
    "string duration": _edit(SWEEP, "duration = 20.0", 'duration = "20"'),
    "negative duration": _edit(SWEEP, "duration = 20.0", "duration = -1.0"),
    "no base": _edit(SWEEP, 'base = "fig4a"\n', ""),
    "unknown metric": _edit(SWEEP, 'metric = "final_cost"', 'metric = "happiness"'),
    "unknown plot key": _edit(SWEEP, 'metric = "final_cost"', 'metric = "final_cost"\ny = 1'),
}


def test_sweep_files_the_loader_refuses_are_refused_by_check_jsonschema(schemas, tmp_path):
    files = []
    for i, (what, text) in enumerate(BAD_SWEEPS.items()):
        path = tmp_path / f"bad{i}.toml"
        path.write_text(text, encoding="utf-8")
        with pytest.raises(SweepError):
            load_sweep(path)
        files.append((what, path))
    errors = _check_jsonschema(schemas["sweep"], [p for _, p in files])
    missed = [what for what, p in files if not errors[str(p)]]
    assert not missed, f"the schema accepts what the sweep loader refuses: {missed}"


# --------------------------------------------------------------------------- editors
def test_taplo_reads_the_schema_line_the_docs_recommend(schemas, tmp_path):
    taplo = _tool("taplo")
    shutil.copy(schemas["mission"], tmp_path / "mission.schema.json")
    good = tmp_path / "good.toml"
    good.write_text("#:schema ./mission.schema.json\n" + EXAMPLE, encoding="utf-8")
    bad = tmp_path / "bad.toml"
    bad.write_text("#:schema ./mission.schema.json\n" + BAD_MISSIONS["string for a number"])

    def check(path: Path) -> subprocess.CompletedProcess:
        return subprocess.run([taplo, "check", path.name], cwd=tmp_path, capture_output=True,
                              text=True, timeout=60)  # fmt: skip

    ok = check(good)
    assert ok.returncode == 0, ok.stderr
    refused = check(bad)
    assert refused.returncode == 1
    assert '"0.1" is not of type "number"' in refused.stderr
    assert "bad.toml:11:11" in refused.stderr  # line and column of spacing's value


def test_taplo_binds_the_schema_by_file_name_with_the_docs_config(schemas, tmp_path):
    taplo = _tool("taplo")
    shutil.copy(schemas["mission"], tmp_path / "mission.schema.json")
    page = (ROOT / "docs" / "how-to" / "editor.md").read_text(encoding="utf-8")
    config = re.search(r"```toml\n(\[\[rule\]\].*?)```", page, flags=re.S)
    assert config, "the taplo configuration of docs/how-to/editor.md"
    (tmp_path / ".taplo.toml").write_text(config.group(1), encoding="utf-8")
    (tmp_path / "missions").mkdir()
    (tmp_path / "missions" / "good.toml").write_text(EXAMPLE, encoding="utf-8")
    (tmp_path / "missions" / "bad.toml").write_text(BAD_MISSIONS["unknown law"])
    run = [taplo, "check"]
    good = subprocess.run([*run, "missions/good.toml"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert good.returncode == 0, good.stderr
    bad = subprocess.run([*run, "missions/bad.toml"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert bad.returncode == 1 and '"teleport" is not one of' in bad.stderr, bad.stderr
