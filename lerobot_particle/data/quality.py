"""What ingestion and preparation drop, per phase and object (printed and stored in the metadata).

- :func:`reading_counts`: per phase and object of one raw demonstration, how many readings
  (frame x particle) are invalid (the tracker lost the particle, depth was invalid) and how
  many tracks have no valid reading at all / at least one invalid reading in the phase (the
  latter are the tracks the cleaning of thesis 4.2.1 drops whole);
- :func:`cleaning_counts`: per phase and object, how many tracks
  :func:`~lerobot_particle.geometry.clean_tracks` keeps and drops, by reason — the very call
  (same arguments, no randomness) that preparation makes.

Counts add up over demonstrations with :func:`add_counts`; :func:`counts_table` prints them.
"""

from __future__ import annotations

import numpy as np

from .. import geometry as g
from .prepared import ACTIONS


def phase_slices(phases: list[str]) -> dict[str, slice]:
    """Frame ranges of contiguous phases, in order of appearance (``{"pick": slice(0, 40), ...}``)."""
    out: dict[str, slice] = {}
    start = 0
    for t in range(1, len(phases) + 1):
        if t == len(phases) or phases[t] != phases[start]:
            out.setdefault(phases[start], slice(start, t))
            start = t
    return out


def reading_counts(valid: dict[str, np.ndarray], phases: list[str]) -> dict[str, dict[str, dict[str, int]]]:
    """``{phase: {object: {"tracks", "readings", "invalid_readings", "tracks_without_valid_reading",
    "tracks_with_invalid_readings"}}}`` of one demonstration."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for phase, sl in phase_slices(phases).items():
        out[phase] = {}
        for obj, v in valid.items():
            v = np.asarray(v, dtype=bool)[sl]
            out[phase][obj] = {"tracks": int(v.shape[1]), "readings": int(v.size), "invalid_readings": int((~v).sum()),
                               "tracks_without_valid_reading": int((~v.any(axis=0)).sum()),
                               "tracks_with_invalid_readings": int((~v.all(axis=0)).sum())}
    return out


def cleaning_counts(tracks: dict[str, np.ndarray], valid: dict[str, np.ndarray], phases: list[str],
                    objects: tuple[str, ...], measured: dict[str, np.ndarray] | None = None
                    ) -> dict[str, dict[str, dict[str, int]]]:
    """``{phase: {object: {"tracks", "filled_readings", "kept", <reason>: dropped}}}``: what
    ``clean_tracks`` keeps of each object's phase track (reasons: ``invalid_depth``,
    ``median_outlier``, ``far_from_mean``), as ``prepare`` does; ``filled_readings``: the valid
    readings that were not ``measured`` (``prepare.complete_episode`` completed them).
    A phase whose cleaning fails (too few tracks survive) is not counted: preparation stops there."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for phase, sl in phase_slices(phases).items():
        out[phase] = {}
        for obj in objects:
            try:
                cleaned = g.clean_tracks(tracks[obj][sl], valid[obj][sl])
            except g.GeometryError:
                continue
            seen = np.asarray((measured or valid)[obj][sl], dtype=bool)
            filled = int((np.asarray(valid[obj][sl], dtype=bool) & ~seen).sum())
            row = {"tracks": int(tracks[obj].shape[1]), "filled_readings": filled, "kept": int(len(cleaned.kept))}
            row.update({reason: int(len(idx)) for reason, idx in cleaned.dropped.items()})
            out[phase][obj] = row
    return out


def add_counts(total: dict, counts: dict) -> dict:
    """Add nested ``{phase: {object: {name: int}}}`` counts into ``total`` (in place; returned)."""
    for phase, by_obj in counts.items():
        for obj, row in by_obj.items():
            dest = total.setdefault(phase, {}).setdefault(obj, {})
            for k, v in row.items():
                dest[k] = dest.get(k, 0) + int(v)
    return total


def counts_table(counts: dict, columns: tuple[str, ...]) -> str:
    """One line per phase and object: ``pour   bottle  invalid_readings 12 / 9000 ...``."""
    rows = []
    order = [p for p in ACTIONS if p in counts] + [p for p in counts if p not in ACTIONS]
    for phase in order:
        for obj, row in counts[phase].items():
            cells = [f"{c} {row.get(c, 0)}" for c in columns]
            rows.append(f"  {phase:6s} {obj:8s} " + ", ".join(cells))
    return "\n".join(rows)
