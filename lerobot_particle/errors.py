"""The error contract of lerobot-particle (docs/errors.md).

Every error this package raises for *bad input* — an argument, a file, a dataset, a
checkpoint the user gave — is a :class:`ParticleError`: its message is one line that names
the bad thing, what was seen and how to fix it. The layers keep their own subclasses
(``ParticleDataError``, ``GeometryError``, ``ParticlePolicyError``), which stay
``ValueError`` subclasses as before. ``lerobot-particle`` prints a ``ParticleError`` (and
``gym_pour``'s ``PourEnvError``, caught by class: gym_pour cannot import this package) as
one line on stderr and exits with status 2; anything else is a bug and keeps its traceback.

Foreign exceptions raised while a library reads a file the user gave (a truncated
checkpoint, JSON or parquet file, a bad repo id) are translated *where they arise*, with
:func:`reading` around the read, into a ``ParticleError`` that names the path. The
translation is deliberately narrow: only the exception types a broken file produces
(:func:`foreign_file_errors`), only around the read itself, so a bug of ours elsewhere is
never dressed up as "your file is broken". Importing this module is cheap (no torch,
LeRobot or MuJoCo).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import zipfile
from pathlib import Path

#: Set this environment variable to 1 to see the full traceback of a ParticleError too.
TRACEBACK_ENV = "LEROBOT_PARTICLE_TRACEBACK"


class ParticleError(ValueError):
    """Bad input to lerobot-particle: the base of every error of ours.

    The message is one line: the argument, file or field, what was seen, and the fix.
    """


class ParticleUsageError(ParticleError):
    """A command-line value argparse accepts but the command cannot use (a range, a combination)."""


# Foreign exception classes that a broken *file* produces, by module and name: the modules
# are only looked up once loaded (a library that raised is loaded), so nothing heavy is imported.
_FOREIGN_FILE_ERRORS = (
    ("safetensors", "SafetensorError"),
    ("pyarrow.lib", "ArrowException"),
    ("datasets.exceptions", "DatasetsError"),
    ("draccus.utils", "DraccusException"),
    ("huggingface_hub.errors", "HFValidationError"),
)


def foreign_file_errors() -> tuple[type[BaseException], ...]:
    """The exception types :func:`reading` translates: what the standard library, safetensors,
    pyarrow, datasets, draccus and huggingface_hub raise on a missing, truncated or malformed
    file or a malformed repo id. Never ``Exception`` itself."""
    found: list[type[BaseException]] = [OSError, EOFError, UnicodeDecodeError, json.JSONDecodeError, zipfile.BadZipFile]
    for module, name in _FOREIGN_FILE_ERRORS:
        cls = getattr(sys.modules.get(module), name, None)
        if isinstance(cls, type) and issubclass(cls, BaseException):
            found.append(cls)
    return tuple(found)


def one_line(exc: BaseException | str, limit: int = 600) -> str:
    """The message of ``exc`` on one line (whitespace runs collapsed), at most ``limit`` characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def pour_env_error_class() -> type[BaseException] | None:
    """gym_pour's ``PourEnvError`` if gym_pour is loaded (it raised it, if it did), else None."""
    cls = getattr(sys.modules.get("gym_pour.errors"), "PourEnvError", None)
    return cls if isinstance(cls, type) else None


def is_user_error(exc: BaseException) -> bool:
    """True for the typed input errors of the contract: ours and gym_pour's."""
    env_error = pour_env_error_class()
    return isinstance(exc, ParticleError) or (env_error is not None and isinstance(exc, env_error))


@contextlib.contextmanager
def reading(path, what: str, error: type[ParticleError] = ParticleError, fix: str = "", also: tuple = ()):
    """Translate what a library raises while it reads the user's file ``path`` into ``error``.

    ``what`` says what the file should be ("not a readable safetensors file"), ``fix`` how to
    repair it. Only :func:`foreign_file_errors` (plus the types in ``also``) are translated;
    a :class:`ParticleError` passes through, and any other exception stays what it is.
    """
    try:
        yield
    except ParticleError:
        raise
    except Exception as exc:
        if not isinstance(exc, foreign_file_errors() + tuple(also)):
            raise
        ours = next((e for e in _chain(exc) if isinstance(e, ParticleError)), None)
        if ours is not None:  # e.g. our config's own check, wrapped by draccus
            raise type(ours)(f"{path}: {one_line(ours)}") from exc
        raise error(f"{path}: {what} ({type(exc).__name__}: {one_line(exc, 300)}){fix}") from exc


def _chain(exc: BaseException):
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        yield exc
        exc = exc.__cause__ or exc.__context__


def read_json_file(path, what: str, error: type[ParticleError] = ParticleError, fix: str = ""):
    """The JSON in the user's file ``path``; a missing, unreadable or invalid file is ``error``."""
    path = Path(path)
    if not path.exists():
        raise error(f"{path}: {what} not found{fix}")
    if not path.is_file():
        raise error(f"{path}: {what} is a folder, not a file{fix}")
    with reading(path, f"not a readable JSON {what}", error, fix):
        return json.loads(path.read_text())


def check_repo_id(repo_id: str, flag: str = "--repo-id") -> str:
    """``repo_id`` if it is a valid Hugging Face repo id (``name`` or ``namespace/name``)."""
    from huggingface_hub.errors import HFValidationError
    from huggingface_hub.utils import validate_repo_id

    try:
        validate_repo_id(str(repo_id))
    except HFValidationError as exc:
        raise ParticleUsageError(f"{flag} {repo_id!r}: not a valid Hugging Face repo id ({one_line(exc, 200)}); "
                                 "use letters, digits, '-', '_' and '.', e.g. you/pour_raw") from None
    return str(repo_id)


CHECKPOINT_FIX = "; pass a checkpoint folder written by lerobot-train (.../checkpoints/<step>/pretrained_model)"


def check_checkpoint(path, *, processors: bool = False, parse_config: bool = True,
                     policy_type: str | None = None) -> Path | str:
    """Check a policy checkpoint the user named (``--policy.path``) before anything loads it.

    A local folder must hold a JSON ``config.json`` with a policy ``type`` that LeRobot can
    parse (``parse_config``: through ``PreTrainedConfig.from_pretrained``, which imports
    LeRobot) and a complete ``model.safetensors`` (and, with ``processors``, LeRobot's
    ``policy_preprocessor.json`` and ``policy_postprocessor.json``; with ``policy_type``, the
    config's type must be that one). A path that is no local folder is accepted only as a
    well-formed hub id (``namespace/name``) that can be fetched: online, or found in the
    local cache when ``HF_HUB_OFFLINE`` is set. Raises ``ParticlePolicyError``.
    """
    from .policy.errors import ParticlePolicyError

    p = Path(str(path)).expanduser()
    if p.exists():
        if not p.is_dir():
            raise ParticlePolicyError(f"{p}: a file, not a checkpoint folder{CHECKPOINT_FIX}")
        config = read_json_file(p / "config.json", "policy config", ParticlePolicyError, CHECKPOINT_FIX)
        if not isinstance(config, dict) or not isinstance(config.get("type"), str):
            raise ParticlePolicyError(f"{p / 'config.json'}: no policy 'type' field; not a LeRobot policy config{CHECKPOINT_FIX}")
        if policy_type is not None and config["type"] != policy_type:
            raise ParticlePolicyError(f"{p / 'config.json'}: a checkpoint of policy type {config['type']!r}, not {policy_type!r}"
                                      f"{CHECKPOINT_FIX}")
        if parse_config:
            import lerobot.policies.factory  # noqa: F401  (registers LeRobot's policy types)
            from lerobot.configs.policies import PreTrainedConfig

            from . import policy  # noqa: F401  (registers "particle")

            # ValueError / TypeError here: LeRobot rejecting the file's content (an unregistered type, ...)
            with reading(p / "config.json", "not a valid policy config", ParticlePolicyError, CHECKPOINT_FIX,
                         also=(ValueError, TypeError)):
                PreTrainedConfig.from_pretrained(p)
        weights = p / "model.safetensors"
        if not weights.is_file():
            raise ParticlePolicyError(f"{weights}: not found; the checkpoint has no weights (an interrupted save?){CHECKPOINT_FIX}")
        from safetensors import safe_open

        with reading(weights, "not a complete safetensors file (truncated or corrupt?)", ParticlePolicyError,
                     CHECKPOINT_FIX), safe_open(str(weights), "np") as f:
            f.keys()
        if processors:
            for name in ("policy_preprocessor.json", "policy_postprocessor.json"):
                read_json_file(p / name, "LeRobot processor config", ParticlePolicyError,
                               "; checkpoints written by lerobot-train carry their processors")
        return p
    text = str(path)
    if text.startswith((".", "/", "~")) or text.count("/") != 1 or (os.sep != "/" and os.sep in text):
        raise ParticlePolicyError(f"{text}: no such checkpoint folder{CHECKPOINT_FIX}")
    try:
        check_repo_id(text, "--policy.path")
    except ParticleUsageError:
        raise ParticlePolicyError(f"{text}: no such checkpoint folder and not a hub id{CHECKPOINT_FIX}") from None
    if os.environ.get("HF_HUB_OFFLINE", "").strip().lower() in ("1", "true", "yes", "on"):
        from huggingface_hub import try_to_load_from_cache

        if not isinstance(try_to_load_from_cache(text, "config.json"), str):
            raise ParticlePolicyError(f"{text}: no such checkpoint folder, and HF_HUB_OFFLINE is set with no cached "
                                      f"download of that hub id{CHECKPOINT_FIX}")
    return text


def check_output_path(path, flag: str = "--output", *, inputs: dict | None = None) -> Path:
    """An output path that overlaps none of ``inputs`` (``{description: path}``): writing it
    must never destroy what the command reads."""
    out = Path(path).expanduser().resolve()
    for name, given in (inputs or {}).items():
        src = Path(given).expanduser().resolve()
        if out == src or src in out.parents or out in src.parents:
            relation = "is" if out == src else ("lies inside" if src in out.parents else "contains")
            raise ParticleUsageError(f"{flag} {path}: {relation} the {name} {given}; writing it would destroy the input; "
                                     "choose an output folder outside it")
    return out
