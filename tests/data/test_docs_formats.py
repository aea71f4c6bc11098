"""What docs/data.md and docs/policy.md state about the prepared format is what ``prepare``
writes and what the policy asks LeRobot for (checked against a real prepared dataset)."""

import json
import re
from pathlib import Path

import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_particle.data.prepared import VALIDATION_DIR
from lerobot_particle.data.synthetic_dataset import make_synthetic_prepared_dataset
from lerobot_particle.policy import ParticleDiffusionConfig
from lerobot_particle.policy.validation import load_prepared_episodes

REPO = Path(__file__).resolve().parents[2]
ROW = re.compile(r"^\| `([^`]+)` \| (\w+)(?: \(([\d, ]+)\))? \| (.+) \|$")


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    end = text.find("\n## ", start + len(heading))
    return text[start:end if end > 0 else None]


def _documented_rows(section: str) -> dict[str, tuple[str, tuple[int, ...] | None]]:
    rows = {}
    for line in section.splitlines():
        m = ROW.match(line.strip())
        if m:
            shape = tuple(int(x) for x in m[3].split(",") if x.strip()) if m[3] else None
            rows[m[1]] = (m[2], shape)
    return rows


@pytest.fixture(scope="module")
def prepared(tmp_path_factory):
    root = tmp_path_factory.mktemp("docs") / "prepared"
    make_synthetic_prepared_dataset(root, n_demos=5, seed=0, repo_id="local/docs")  # N = 25, T = 100: the docs' shapes
    return root


def test_data_md_prepared_table_is_the_written_format(prepared):
    section = _section((REPO / "docs" / "data.md").read_text(), "## Prepared")
    rows = _documented_rows(section)
    info = json.loads((prepared / "meta" / "info.json").read_text())
    particle_features = {k: v for k, v in info["features"].items() if k.startswith("observation.") or k == "action"}
    assert set(rows) == set(particle_features) | {"task"}, "every written feature is documented, nothing else"
    for key, ft in particle_features.items():
        assert rows[key] == (ft["dtype"], tuple(ft["shape"])), f"{key}: docs say {rows[key]}, prepare writes {ft}"
    assert rows["task"][0] == "string"
    ds = LeRobotDataset("local/docs", root=prepared)
    assert "**one frame per sample**" in section and ds.meta.total_frames == ds.meta.total_episodes
    item = ds[0]
    assert tuple(item["action"].shape) == rows["action"][1] and item["task"] in section


def test_data_md_split_layout_is_the_written_layout(prepared):
    section = _section((REPO / "docs" / "data.md").read_text(), "## Prepared")
    assert f"data/prepared/{VALIDATION_DIR}/" in section
    meta = json.loads((prepared / "meta" / "particle.json").read_text())
    for key in ("splits", "source_episodes", "written_by"):
        assert key in meta and f"`{key}`" in section, key
    n_train = len(meta["splits"]["train"])
    assert LeRobotDataset("local/docs", root=prepared).meta.total_episodes == n_train
    assert len(load_prepared_episodes(prepared).tracks) == n_train + len(meta["splits"]["validation"])
    assert f"(format {meta['format_version']})" in section


def test_policy_md_states_the_lerobot_hooks_of_the_config():
    text = (REPO / "docs" / "policy.md").read_text()
    cfg = ParticleDiffusionConfig()
    for hook in ("action_delta_indices", "observation_delta_indices", "drop_n_last_frames"):
        m = re.search(rf"`{hook}` (\w+)", text)
        assert m, f"docs/policy.md does not state {hook}"
        assert m[1] == str(getattr(cfg, hook)), f"docs say {hook} {m[1]}, the config has {getattr(cfg, hook)}"
    assert "the whole (T, N, 3) track" in text
