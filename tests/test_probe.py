"""sfbench probe: a blind policy provably ignores the image; a sighted one does not."""
import pytest
from test_training import demo_dir  # noqa: F401  (fixture: a synthetic pick_cube dataset at 32 px)
from typer.testing import CliRunner

from robustbench_sf.cli import app
from robustbench_sf.tools.probe import held_out_windows, probe
from robustbench_sf.train.checkpoint import load_policy
from robustbench_sf.train.training import train_policy


@pytest.fixture(scope="module")
def trained(demo_dir, tmp_path_factory):  # noqa: F811
    out = tmp_path_factory.mktemp("probe")
    return {name: train_policy(name, "pick_cube", "test", epochs=1, out=out / f"{name}.safetensors", data=demo_dir,
                               progress=False) for name in ("a2a", "a2a_blind")}


def test_blind_policy_ignores_the_image_and_sighted_one_does_not(trained):
    changes = {}
    for name, path in trained.items():
        policy = load_policy(path)
        windows = held_out_windows(policy, "pick_cube", episodes=1, frames=8, image_size=32)
        changes[name] = {r["probe"]: r["change"] for r in probe(policy, windows)}
    assert changes["a2a_blind"]["image greyed"] == 0.0
    assert changes["a2a"]["image greyed"] > 1e-4
    for rows in changes.values():
        assert rows["history zeroed (training mid-range)"] > 0.0


def test_probe_command_prints_the_table(trained, tmp_path):
    res = CliRunner().invoke(app, ["probe", "--task", "pick_cube", "--policy", "a2a", "--checkpoint",
                                   str(trained["a2a"]), "--frames", "4", "--episodes", "1", "--out",
                                   str(tmp_path / "p.md")])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "p.md").read_text()
    assert "| image greyed |" in text and "sampling noise" in text
