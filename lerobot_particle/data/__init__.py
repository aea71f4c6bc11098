"""Data formats: raw particle-track datasets, tracker ingestion, and the prepared dataset."""

from .errors import ParticleDataError
from .prepared import (
    ACTIONS,
    PARTICLE_META_FILE,
    ParticleMeta,
    PreparedSample,
    feature_stats_table,
    load_particle_meta,
    particle_key,
    prepared_features,
    track_from_action,
    write_prepared_dataset,
)

__all__ = [
    "ACTIONS",
    "PARTICLE_META_FILE",
    "ParticleDataError",
    "ParticleMeta",
    "PreparedSample",
    "feature_stats_table",
    "load_particle_meta",
    "particle_key",
    "prepared_features",
    "track_from_action",
    "write_prepared_dataset",
]
