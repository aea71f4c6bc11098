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


class HubError(ParticleError):
    """The Hugging Face hub could not take a push: unreachable, offline mode, no or a bad token, a repo
    the token may not write to. The message says which, and how to retry."""


def _hub_class(name: str):
    cls = getattr(sys.modules.get("huggingface_hub.errors"), name, None)
    return cls if isinstance(cls, type) else None


def _unreachable(exc: BaseException) -> bool:
    """A connection that never reached the hub (httpx / requests / the socket layer)."""
    for e in _chain(exc):
        module = type(e).__module__.split(".")[0]
        if module in ("httpx", "httpcore") and type(e).__name__ in ("ConnectError", "ConnectTimeout", "ReadTimeout",
                                                                     "TimeoutException", "ProxyError", "NetworkError"):
            return True
        if (module in ("requests", "urllib3") and "Connect" in type(e).__name__) or isinstance(e, ConnectionError):
            return True
    return False


@contextlib.contextmanager
def hub_errors(repo_id: str, what: str = "push"):
    """Turn what ``huggingface_hub`` raises while it talks to the hub about ``repo_id`` into one
    :class:`HubError` line naming the cause and the retry; a :class:`ParticleError` passes through."""
    try:
        yield
    except ParticleError:
        raise
    except Exception as exc:
        endpoint = os.environ.get("HF_ENDPOINT", "https://huggingface.co")
        retry = f"then run the {what} again"
        offline, no_token, http = (_hub_class(n) for n in ("OfflineModeIsEnabled", "LocalTokenNotFoundError",
                                                           "HfHubHTTPError"))
        if offline is not None and isinstance(exc, offline):
            raise HubError(f"{repo_id}: HF_HUB_OFFLINE is set, so the hub cannot be reached; unset it once you are "
                           f"online, {retry}") from exc
        if no_token is not None and isinstance(exc, no_token):
            raise HubError(f"{repo_id}: no Hugging Face token found; log in with `hf auth login` or set HF_TOKEN, "
                           f"{retry}") from exc
        status = getattr(getattr(exc, "response", None), "status_code", None)
        if http is not None and isinstance(exc, http) and status is not None:
            causes = {401: "the hub refused the token (invalid or expired); log in again with `hf auth login` or set "
                           "HF_TOKEN",
                      403: "the token may not write there: the repo belongs to another owner, or the token is "
                           "read-only; push to a repo of your own (your-name/<repo>) or use a token with write access",
                      404: "no such repo or owner on the hub; check the repo id's owner (your user or an organisation "
                           "you belong to)"}
            cause = causes.get(status, f"the hub answered HTTP {status} ({one_line(exc, 200)}); it may be down, "
                                       "try again later")
            raise HubError(f"{repo_id}: {cause}, {retry}") from exc
        if _unreachable(exc):
            raise HubError(f"{repo_id}: could not reach the hub at {endpoint} ({type(exc).__name__}: "
                           f"{one_line(exc, 200)}); check the network and any proxy (HTTPS_PROXY), {retry}") from exc
        raise


def install_lerobot_excepthook() -> None:
    """In LeRobot's own commands (``lerobot-train``, ``lerobot-eval``), print one of our typed input
    errors, wherever it sits in the exception chain, as one line on stderr and exit with status 2,
    as ``lerobot-particle`` does; anything else keeps LeRobot's traceback. Set
    ``LEROBOT_PARTICLE_TRACEBACK=1`` to see the traceback of ours too."""
    program = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    if not program.startswith(("lerobot-", "lerobot_")) or program.startswith(("lerobot-particle", "lerobot_particle")):
        return
    previous = sys.excepthook

    def one_line_error(kind, exc, tb):
        ours = next((e for e in _chain(exc) if is_user_error(e)), None)
        if ours is None or os.environ.get(TRACEBACK_ENV, "") not in ("", "0"):
            return previous(kind, exc, tb)
        sys.stdout.flush()
        print(f"{program}: error: {one_line(ours, 2000)}", file=sys.stderr, flush=True)
        os._exit(2)  # an excepthook cannot set the exit status any other way

    sys.excepthook = one_line_error
