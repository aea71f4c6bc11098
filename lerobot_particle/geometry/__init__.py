"""Pure geometry: every thesis step as a documented numpy function (no LeRobot, no MuJoCo).

Pipeline order (thesis sections):

- 4.2.1 / 4.3.1 preprocessing: :func:`clean_tracks`, :func:`savgol_smooth`,
  :func:`resample_time`, :func:`resample_points`, :func:`grid_order`, :func:`order_cloud`,
  :func:`prepare_cloud` (one cloud → the model's input, for training and inference alike),
  :func:`to_cup_frame` (origin :func:`cup_centre`),
  :func:`normalize` / :func:`denormalize` with :class:`NormalizationBounds`;
- 4.3.1 augmentation: :func:`augment_observation`, :func:`augment_trajectory`;
- 4.4 selection: :func:`trajectory_features` (eq. 4.9), :func:`fit_feature_stats`,
  :func:`mahalanobis_select` (eq. 4.8, 4.10), :func:`correct_rotation`;
- 4.3.2 rigid poses: :func:`pca_pose`, :func:`kabsch_umeyama`, :func:`poses_from_track`,
  :func:`apply_poses`;
- 5.1 validation: :func:`trajectory_metrics` (Table 5.1 rows).

Every function raises :class:`GeometryError` on bad input.
"""

from .augmentation import apply_similarity, augment_observation, augment_trajectory, similarity_about
from .errors import GeometryError
from .features import (
    FEATURE_NAMES,
    FeatureStats,
    batch_trajectory_features,
    correct_rotation,
    fit_feature_stats,
    initial_distance,
    mahalanobis_select,
    mahalanobis_sq,
    moving_axis,
    regularized_inverse,
    relative_angle,
    target_axis,
    trajectory_features,
)
from .metrics import METRIC_NAMES, chamfer_distance, hausdorff_distance, path_length, step_rotations_deg, trajectory_metrics
from .preprocessing import (
    CUP_CENTRES,
    ORDER_AXES,
    ORDER_Y_DOWN,
    CleanedTracks,
    NormalizationBounds,
    clean_tracks,
    cup_centre,
    denormalize,
    grid_order,
    normalize,
    order_cloud,
    prepare_cloud,
    resample_points,
    resample_time,
    savgol_smooth,
    to_cup_frame,
)
from .rigid import (
    anchor_start,
    apply_poses,
    axis_angle_matrix,
    kabsch_batch,
    kabsch_umeyama,
    pca_pose,
    poses_from_track,
    principal_axes,
    remove_spin,
    retime_poses,
    rotation_angle,
    round_object_axis,
    spin_about_axis,
    vertical_axis_xy,
)
from .synthetic import corrupt_track, cylinder_surface_points, pour_track, synthetic_pour

__all__ = [
    "CUP_CENTRES",
    "FEATURE_NAMES",
    "METRIC_NAMES",
    "ORDER_AXES",
    "ORDER_Y_DOWN",
    "CleanedTracks",
    "FeatureStats",
    "GeometryError",
    "NormalizationBounds",
    "anchor_start",
    "apply_poses",
    "apply_similarity",
    "augment_observation",
    "augment_trajectory",
    "axis_angle_matrix",
    "batch_trajectory_features",
    "chamfer_distance",
    "clean_tracks",
    "correct_rotation",
    "corrupt_track",
    "cup_centre",
    "cylinder_surface_points",
    "denormalize",
    "fit_feature_stats",
    "grid_order",
    "hausdorff_distance",
    "initial_distance",
    "kabsch_batch",
    "kabsch_umeyama",
    "mahalanobis_select",
    "mahalanobis_sq",
    "moving_axis",
    "normalize",
    "order_cloud",
    "path_length",
    "pca_pose",
    "poses_from_track",
    "pour_track",
    "prepare_cloud",
    "principal_axes",
    "regularized_inverse",
    "relative_angle",
    "remove_spin",
    "resample_points",
    "resample_time",
    "retime_poses",
    "rotation_angle",
    "round_object_axis",
    "savgol_smooth",
    "similarity_about",
    "spin_about_axis",
    "step_rotations_deg",
    "synthetic_pour",
    "target_axis",
    "to_cup_frame",
    "trajectory_features",
    "trajectory_metrics",
    "vertical_axis_xy",
]
