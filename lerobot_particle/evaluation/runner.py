"""Running a grid's trials: in this process, in local worker processes, or on a Ray cluster.

A trial is self-contained: its seed (``seeds.trial_seed``) resets the env and torch's RNG, the
policy is reset, and torch runs it on a fixed number of threads. So whichever process runs it,
after whichever other trials, it gives the same record; the results come back in the serial
order (configuration by configuration, trial by trial) and the report is the same, trial for
trial, for any number of workers (apart from the timing fields ``plan_s``, ``episode_s``).

Each worker (a spawned process, or a Ray actor) loads the policy once and runs whole trials,
keeping the env of the configuration it last ran.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

from .errors import EvaluationError

#: Per-trial fields that measure time and differ from run to run.
TIMING_FIELDS = ("plan_s", "episode_s")
#: Environment variables a Ray worker needs as this process has them.
_RAY_ENV_VARS = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "HF_HUB_OFFLINE", "HF_HOME", "HF_LEROBOT_HOME", "OMP_NUM_THREADS")


@dataclass(frozen=True)
class TrialTask:
    """One trial: its place in the serial order, its configuration, index within it and seed."""

    index: int
    configuration: str
    trial: int
    seed: int


@dataclass(frozen=True)
class RunSpec:
    """Everything a worker needs to run trials (plain data: it is pickled to the workers)."""

    policy_path: str
    overrides: dict
    device: str
    env_id: str
    env_kwargs: dict  # gym.make keyword arguments other than the configuration
    torch_threads: int = 1
    stop_when_settled: bool = True  # trial.run_trial: end a trial once the plan is executed and the grains settled
    perception: str = "segmentation"  # "tracker": the re-read clouds through the pixel tracker (TrackedObservation)


class TrialRunner:
    """Loads the policy once; runs trials, keeping the env of the last configuration."""

    def __init__(self, spec: RunSpec):
        import torch

        from .trial import load_policy

        self.spec = spec
        torch.set_num_threads(spec.torch_threads)
        self.policy, self.pre, self.post = load_policy(spec.policy_path, spec.overrides, spec.device)
        self._env = None
        self._env_configuration = None

    def _env_for(self, configuration: str):
        if self._env_configuration != configuration:
            import gymnasium as gym

            import gym_pour  # noqa: F401  (registers the envs)

            self.close()
            self._env = gym.make(self.spec.env_id, configuration=configuration, **self.spec.env_kwargs)
            if self.spec.perception == "tracker":
                from .tracked_observation import TrackedObservation

                self._env = TrackedObservation(self._env)
            self._env_configuration = configuration
        return self._env

    def run(self, task: TrialTask) -> dict:
        from .trial import run_trial

        record = run_trial(self._env_for(task.configuration), self.policy, self.pre, self.post, task.seed,
                           stop_when_settled=self.spec.stop_when_settled)
        return {**record, "configuration": task.configuration, "trial": task.trial}

    def close(self) -> None:
        if self._env is not None:
            self._env.close()
        self._env, self._env_configuration = None, None


def run_trials(spec: RunSpec, tasks: list[TrialTask], *, workers: int | None = None, ray_address: str | None = None,
               on_result: Callable[[dict], None] | None = None) -> tuple[list[dict], dict]:
    """Run ``tasks``; return their records in the order of ``tasks`` and how they ran
    (``{"backend": "serial" | "processes" | "ray", "workers": n, ...}``).

    ``workers``: local processes (None or 1: this process), or with ``ray_address`` the Ray
    actors (None: one per CPU of the cluster). ``ray_address``: ``"local"`` starts a local Ray
    instance, anything else is passed to ``ray.init(address=...)`` (e.g. ``"auto"``,
    ``"ray://head:10001"``). ``on_result`` is called with each record as it arrives.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise EvaluationError(f"workers must be a positive integer, got {workers!r}")
    on_result = on_result or (lambda record: None)
    if ray_address is not None:
        return _run_ray(spec, tasks, workers, ray_address, on_result)
    n = min(workers or 1, max(len(tasks), 1))
    if n == 1:
        return _run_serial(spec, tasks, on_result), {"backend": "serial", "workers": 1}
    return _run_processes(spec, tasks, n, on_result), {"backend": "processes", "workers": n}


def _run_serial(spec: RunSpec, tasks: list[TrialTask], on_result) -> list[dict]:
    import torch

    threads = torch.get_num_threads()
    runner = TrialRunner(spec)
    try:
        records = []
        for task in tasks:
            records.append(runner.run(task))
            on_result(records[-1])
        return records
    finally:
        runner.close()
        torch.set_num_threads(threads)


_WORKER: TrialRunner | None = None


#: how often a worker process looks whether grid-eval's process is still there (s)
PARENT_WATCH_EVERY_S = 1.0


def exit_with_parent(parent_pid: int, every_s: float = PARENT_WATCH_EVERY_S) -> None:
    """End this process once ``parent_pid`` is no longer its parent: a grid-eval killed with
    ``kill`` (not Ctrl-C, which reaches the whole process group) would otherwise leave its
    workers running trials nobody reads."""
    import threading
    import time

    def watch():
        while os.getppid() == parent_pid:
            time.sleep(every_s)
        os._exit(1)
    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _init_worker(spec: RunSpec, parent_pid: int) -> None:
    global _WORKER
    exit_with_parent(parent_pid)
    _WORKER = TrialRunner(spec)


def _worker_run(task: TrialTask) -> tuple[int, dict]:
    return task.index, _WORKER.run(task)


def _run_processes(spec: RunSpec, tasks: list[TrialTask], n: int, on_result) -> list[dict]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    records: dict[int, dict] = {}
    # spawn, not fork: torch, MuJoCo and EGL do not survive a fork of an initialised process
    with ProcessPoolExecutor(max_workers=n, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_init_worker, initargs=(spec, os.getpid())) as pool:
        pending = {pool.submit(_worker_run, task) for task in tasks}
        try:
            while pending:
                # each finished trial is reported (and a failed one raised) as soon as it is done
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    index, record = future.result()  # a trial's exception is raised here
                    records[index] = record
                    on_result(record)
        except BrokenProcessPool as exc:
            raise RuntimeError(f"a grid-eval worker process died ({exc}); its output above says why") from exc
        finally:
            for future in pending:
                future.cancel()
    return [records[task.index] for task in tasks]


class _RayTrialActor:
    """A Ray actor around a :class:`TrialRunner` (made remote by :func:`_run_ray`)."""

    def __init__(self, spec: RunSpec):
        self.runner = TrialRunner(spec)

    def run(self, task: TrialTask) -> tuple[int, dict]:
        return task.index, self.runner.run(task)


def _run_ray(spec: RunSpec, tasks: list[TrialTask], workers: int | None, address: str, on_result) -> tuple[list[dict], dict]:
    try:
        import ray
        from ray.util import ActorPool
    except ImportError as exc:
        raise EvaluationError(f"--ray-address {address!r} needs Ray, the optional 'ray' extra: pip install -e '.[ray]' "
                              f"({exc})") from exc
    if not address:
        raise EvaluationError("ray address is empty: give 'local' (start a local Ray instance), 'auto' or host:port")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # offline: no usage-stats prompt or upload
    started_here = not ray.is_initialized()
    if started_here:
        runtime_env = {"env_vars": {k: os.environ[k] for k in _RAY_ENV_VARS if k in os.environ}}
        if address == "local":
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, runtime_env=runtime_env,
                     configure_logging=False)
        else:
            ray.init(address=address, runtime_env=runtime_env, configure_logging=False)
    actors = []
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        n = min(n, max(len(tasks), 1))
        actor_cls = ray.remote(num_cpus=1)(_RayTrialActor)
        actors = [actor_cls.remote(spec) for _ in range(n)]
        records: dict[int, dict] = {}
        for index, record in ActorPool(actors).map_unordered(lambda actor, task: actor.run.remote(task), tasks):
            records[index] = record
            on_result(record)
        return [records[task.index] for task in tasks], {"backend": "ray", "workers": n, "ray_address": address}
    finally:
        for actor in actors:
            ray.kill(actor)
        if started_here:
            ray.shutdown()
