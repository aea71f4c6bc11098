"""``lerobot-particle view``: recordings written and read back, pictures drawn, bad input refused."""

import numpy as np
import pytest

from lerobot_particle import viewer
from lerobot_particle.policy.validation import load_prepared_episodes

pytest.importorskip("rerun", reason="the viewer extra: pip install 'lerobot_policy_particle[viz]'")


def test_a_prepared_sample_round_trips_through_rerun(tiny_dataset, tmp_path):
    scene = viewer.scene_from_prepared(tiny_dataset, 1)
    path = viewer.write_rrd(scene, tmp_path / "prepared.rrd")
    back = viewer.read_rrd_points(path)
    eps = load_prepared_episodes(tiny_dataset)
    frames = back["/world/bottle"]
    assert sorted(frames) == list(range(eps.tracks.shape[1]))
    for t in (0, 50, 99):
        np.testing.assert_allclose(frames[t], eps.tracks[1, t], atol=1e-6)  # float32 in the recording
    np.testing.assert_allclose(back["/world/cup"][None], eps.targets[1], atol=1e-6)


def test_a_raw_episode_hides_invalid_readings(tmp_path):
    from lerobot_particle.data.raw import RawEpisode, write_raw_dataset

    rng = np.random.default_rng(0)
    tracks = {"bottle": rng.normal(size=(6, 8, 3)), "cup": rng.normal(size=(6, 5, 3))}
    valid = {"bottle": np.ones((6, 8), bool), "cup": np.ones((6, 5), bool)}
    valid["bottle"][2, :3] = False
    phases = ["pick"] * 2 + ["pour"] * 2 + ["place"] * 2
    write_raw_dataset([RawEpisode(tracks, valid, phases)], tmp_path / "raw", "local/raw", objects={"bottle": 8, "cup": 5},
                      camera=None, source={"kind": "test"}, fps=10)
    scene = viewer.scene_from_raw(tmp_path / "raw", 0)
    back = viewer.read_rrd_points(viewer.write_rrd(scene, tmp_path / "raw.rrd"))
    assert len(back["/world/bottle"][2]) == 5 and len(back["/world/bottle"][3]) == 8
    np.testing.assert_allclose(back["/world/bottle"][2], tracks["bottle"][2, 3:], atol=1e-6)
    assert scene.captions[3].endswith("pour")


@pytest.mark.slow
def test_a_plan_shows_candidates_selection_and_poses(tiny_meta, tiny_dataset, tmp_path):
    from policy_helpers import make_tiny_policy

    policy = make_tiny_policy(tiny_meta, num_candidates=4).eval()
    scene = viewer.scene_from_plan(policy, tiny_dataset, 0, seed=0, show_candidates=3)
    assert {"candidates/0", "candidates/2", "selected", "ground truth"} <= set(scene.moving)
    assert "bottle pose" in scene.poses and scene.num_frames == len(scene.poses["bottle pose"]) == 100
    back = viewer.read_rrd_points(viewer.write_rrd(scene, tmp_path / "plan.rrd"))
    np.testing.assert_allclose(back["/world/selected"][0], scene.moving["selected"][0], atol=1e-6)
    png = viewer.render_png(scene, tmp_path / "plan.png", frames=3)
    mp4 = viewer.render_mp4(scene, tmp_path / "plan.mp4", fps=20, size_px=(320, 240))
    assert png.stat().st_size > 10_000 and mp4.stat().st_size > 1_000
    import av

    with av.open(str(mp4)) as container:
        assert sum(1 for _ in container.decode(video=0)) == scene.num_frames


def test_view_cli_and_bad_indices(tiny_dataset, tmp_path, capsys):
    from lerobot_particle.cli import main

    assert main(["view", "prepared", "--root", str(tiny_dataset), "--index", "2", "--output", str(tmp_path / "v"), "--png"]) == 0
    assert (tmp_path / "v.rrd").is_file() and (tmp_path / "v.png").is_file()
    with pytest.raises(viewer.ViewerError, match="sample 99 out of range"):
        viewer.scene_from_prepared(tiny_dataset, 99)


def test_the_title_names_the_kind_once(tmp_path):
    assert viewer._dataset_name(tmp_path / "prepared", "prepared") == "prepared"
    assert viewer._dataset_name(tmp_path / "pour_v2", "prepared") == "prepared pour_v2"
    assert viewer._dataset_name(tmp_path / "raw", "raw") == "raw"
