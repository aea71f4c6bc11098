"""The closed loop's clouds through the pixel tracker, and the results page's seeing sections."""

import json

import numpy as np
import pytest

from lerobot_particle.evaluation.report import write_report


def _trials(outcomes):
    return [{"configuration": "A1->C1", "seed": i, "outcome": o} for i, o in enumerate(outcomes)]


def test_the_closed_loop_re_reads_the_clouds_through_the_tracker():
    import gymnasium as gym

    import gym_pour  # noqa: F401
    from lerobot_particle.evaluation.tracked_observation import TRACKER_IMAGE_HW, TrackedObservation

    env = TrackedObservation(gym.make("gym_pour/PourFranka-v0", configuration="A1->C1", image_size=TRACKER_IMAGE_HW,
                                      obs_every=0, n_grains=5, start_lift_m=0.09))
    obs, info = env.reset(seed=3)
    first = {k: obs[k].copy() for k in ("particles.bottle", "particles.cup")}
    assert info["tracked_valid"]["bottle"] > 0 and info["tracked_valid"]["cup"] > 0
    hold = env.unwrapped.bottle_pose()
    for _ in range(3):
        obs, _, _, _, info = env.step(hold)
    for name in ("bottle", "cup"):
        cloud = obs[f"particles.{name}"]
        assert cloud.shape == first[f"particles.{name}"].shape and cloud.dtype == np.float32
        assert info["tracked_valid"][name] >= 8
        assert not np.array_equal(cloud, first[f"particles.{name}"])  # the tracker's, not the reset's
        # the tracked cloud lies where the object is: its centroid within 3 cm of the observed one's
        assert np.linalg.norm(cloud.mean(0) - first[f"particles.{name}"].mean(0)) < 0.03
    env.close()


def test_perception_defaults_to_the_tracker_only_for_a_closed_loop():
    from types import SimpleNamespace

    from lerobot_particle.evaluation.errors import EvaluationError
    from lerobot_particle.evaluation.grid import resolve_perception

    assert resolve_perception(None, SimpleNamespace(type="particle", replan_hz=1.0)) == "tracker"
    assert resolve_perception(None, SimpleNamespace(type="particle", replan_hz=0.0)) == "segmentation"
    assert resolve_perception(None, SimpleNamespace(type="diffusion")) == "segmentation"
    assert resolve_perception("segmentation", SimpleNamespace(type="particle", replan_hz=1.0)) == "segmentation"
    with pytest.raises(EvaluationError, match="perception"):
        resolve_perception("sam", SimpleNamespace(type="particle"))


def test_the_page_sets_each_split_beside_an_earlier_page(tmp_path):
    from lerobot_particle.evaluation.results_page import build_results_page

    meta = {"seed": 0, "commit": "new", "machine": "x", "utc": "now"}
    write_report(_trials(["perfect"] * 8), tmp_path / "now" / "franka_grid", meta)
    write_report(_trials(["perfect"] * 2 + ["fail"] * 6), tmp_path / "then" / "franka_grid", {**meta, "commit": "old"})
    write_report(_trials(["perfect"] * 4), tmp_path / "other" / "franka_grid", {**meta, "commit": "other"})
    page = build_results_page(tmp_path / "now", compare=tmp_path / "then")
    assert "## Against the earlier page" in page
    assert "| Franka grid, lifted | 100.0 % [67.6–100.0] (8/8) | 25.0 % [7.1–59.1] (2/8) | higher | `old` |" in page
    assert "Against the earlier page" not in build_results_page(tmp_path / "now", compare=tmp_path / "other")


def test_the_page_reports_the_tracking_error_and_the_readme_the_job(tmp_path):
    from lerobot_particle.evaluation.publish import headline_table
    from lerobot_particle.evaluation.results_page import build_results_page

    runs = tmp_path / "runs"
    write_report(_trials(["perfect"] * 4), runs / "franka_grid", {"seed": 0, "commit": "c", "machine": "x", "utc": "now"})
    obj = {"median_mm": 2.1, "p95_mm": 9.9, "valid_share": 0.55, "readings": 10}
    (runs / "pipeline.json").write_text(json.dumps({
        "config": {"demos": 50}, "provenance": {"seed": 0, "commit": "c"},
        "wall_times_s": {"collect_s": 240.0, "train_s": 1500.0, "total_s": 2500.0},
        "tracking": {"bottle": obj, "cup": {**obj, "median_mm": 1.0}, "all": obj, "tracker_s_per_demo": 2.5}}))
    page = build_results_page(runs)
    assert "## Seeing: the tracks against the simulator's truth" in page
    assert "| the main job's 50 | the collect default | 2.1 / 9.9 | 55 % | 1.0 / 9.9 | 55 % | 2.50 | 0 | `c` |" in page
    table = headline_table(runs)
    assert "The main job took 41.7 min (collect 4.0, train 25.0 min)." in table
    assert "bottle median 2.1 mm, 95th percentile 9.9 mm" in table
    record = json.loads((runs / "pipeline.json").read_text())
    record.update(config={"demos": 50, "resume": True}, wall_times_s={"franka_full_s": 120.0, "total_s": 120.0})
    (runs / "pipeline.json").write_text(json.dumps(record))
    assert ("The main job, resumed (the steps not timed here reused an earlier run's outputs), took 2.0 min "
            "(franka full 2.0 min).") in headline_table(runs)


def test_the_page_sets_the_speed_benchmarks_before_beside_after(tmp_path):
    from lerobot_particle.evaluation.publish import archive_reports
    from lerobot_particle.evaluation.results_page import build_results_page

    runs = tmp_path / "runs"
    write_report(_trials(["perfect"] * 4), runs / "franka_grid", {"seed": 0, "commit": "c", "machine": "x", "utc": "now"})
    side = {"batch_ms": 60.0, "update_s": 0.13, "data_s": 0.07, "step_s": 0.20}
    (runs / "bench_train_step.json").write_text(json.dumps({
        "sides": {"before": {"commit": "old", "prepared_format": 2, **side},
                  "after": {"commit": "new", "prepared_format": 3, **side, "step_s": 0.12}},
        "step_ratio": 0.6, "loader_ratio": 0.5, "meta": {"steps": 300, "rounds": 2, "machine": "m", "seed": 0}}))
    plans = {"median_s": 0.7, "p90_s": 0.9, "max_s": 1.6, "feasible": 23, "trials": 24, "past_first_trials": 2,
             "past_first_median_s": 1.2, "past_first_max_s": 1.6}
    (runs / "bench_plan_times.json").write_text(json.dumps({
        "arms": {"ur5e": {"before": {"commit": "old", "overrides": {}, **plans},
                          "after": {"commit": "new", "overrides": {"num_inference_steps": 2}, **plans, "median_s": 0.25}}},
        "meta": {"trials_per_configuration": 1, "machine": "m", "seed": 0}}))
    page = build_results_page(runs)
    assert "## Speed: before and after, side by side" in page
    assert "| after `new` | 3 | 60.0 | 0.130 | 0.070 | 0.120 |" in page and "**0.60**" in page
    assert "| ur5e | after `new` | 2 | 0.25 | 0.90 | 1.60 | 2, 1.20, 1.60 | 23/24 |" in page
    assert "bench_closed_loop" not in page  # not run: no table
    archive = archive_reports(runs, tmp_path / "archive")
    assert (archive / "bench_train_step.json").is_file() and (archive / "bench_plan_times.json").is_file()
    assert "| after `new` | 3 | 60.0 | 0.130 | 0.070 | 0.120 |" in build_results_page(archive)  # the page of the archive
