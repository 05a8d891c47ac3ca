"""``costream eval --ray auto|HOST:PORT``: trials as Ray tasks (the optional ``ray`` extra).

``auto`` starts a fresh Ray instance inside this process (``--jobs`` CPUs, or all of them; a
short temporary folder under /tmp, no dashboard, a capped object store) and stops it when the
sweep ends; ``HOST:PORT`` joins a running cluster through its head's GCS address (as with
``ray.init(address=...)``, this process must run on a node of that cluster, and the task files
must be readable at the same paths on every node). Each trial is one Ray task; its record
comes back to the driver, which alone writes ``trials.jsonl`` (a trial is a pure function of
task, condition, seed and profile, so a task that Ray retries after its worker died gives the
same record). Workers get ``OMP_NUM_THREADS=1`` and the driver's ``MUJOCO_GL`` /
``PYOPENGL_PLATFORM`` through the job's ``runtime_env``.

Everything that can go wrong before the first trial (Ray not installed, an address that is
not ``auto`` or ``HOST:PORT``, nothing listening there, something that is not a Ray head
listening there) raises :class:`RayUnavailableError`, a ``ValueError``: ``costream eval``
exits 2.
"""

from __future__ import annotations

import contextlib
import importlib.util
import ipaddress
import logging
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

VALID_FORMS = (
    "valid forms: auto (start a local Ray instance) or HOST:PORT (a running Ray head's "
    "address, e.g. 127.0.0.1:6379)"
)
INSTALL_HINT = "pip install costream[ray]"
#: how long the reachability check waits for a TCP connection to the head
CONNECT_TIMEOUT_S = 2.0
#: ``ray.init`` to an address that accepts TCP but is not a Ray head: one GCS attempt whose
#: cluster-id request waits this long (instead of Ray's 20 attempts of ~40 s each)
GCS_JOIN_TIMEOUT_S = 5
#: the object store of an ``auto`` instance: trial records are a few kB
AUTO_OBJECT_STORE_BYTES = 200 * 1024**2
#: attempts Ray makes after a worker dies mid-trial (trials are idempotent)
TRIAL_RETRIES = 3
#: environment variables passed on to the workers when the driver has them
FORWARDED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM")


class RayUnavailableError(ValueError):
    """``--ray`` cannot be used as given; raised before any trial runs (exit 2)."""


@dataclass(frozen=True)
class RayTarget:
    """Where ``--ray`` sends the trials: a fresh local instance, or a cluster's head."""

    text: str
    host: str | None = None  # None: ``auto``
    port: int | None = None

    @property
    def auto(self) -> bool:
        return self.host is None

    @property
    def address(self) -> str:
        return "local" if self.host is None else f"{self.host}:{self.port}"

    @property
    def on_loopback(self) -> bool:
        if self.host is None or self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False


def parse_ray_address(text: str) -> RayTarget:
    """``auto`` or ``HOST:PORT`` (``[::1]:PORT`` for IPv6); anything else raises."""
    s = text.strip()
    if s == "auto":
        return RayTarget(text)
    host, sep, port_text = s.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    ok_host = bool(host) and not any(c.isspace() for c in host) and "/" not in host
    if sep and ok_host and port_text.isdigit() and 1 <= int(port_text) <= 65535:
        return RayTarget(text, host, int(port_text))
    raise RayUnavailableError(f"--ray {text!r} is not a Ray address; {VALID_FORMS}")


def ray_installed() -> bool:
    return importlib.util.find_spec("ray") is not None


def require_ray() -> None:
    if not ray_installed():
        raise RayUnavailableError(
            f"--ray needs Ray, which is not installed: {INSTALL_HINT} (or pip install 'ray>=2.9')"
        )


def check_ray_option(text: str) -> RayTarget:
    """What ``costream eval`` checks first: the address's form, then that Ray is installed."""
    target = parse_ray_address(text)
    require_ray()
    return target


def driver_environment(target: RayTarget) -> dict[str, str]:
    """Environment the driver sets (where the user has not) before importing Ray."""
    env = {
        "RAY_USAGE_STATS_ENABLED": "0",
        # no token: a fresh instance on loopback, or a cluster started with auth disabled
        # (a cluster with token auth: set RAY_AUTH_MODE=token and the token as Ray documents)
        "RAY_AUTH_MODE": "disabled",
    }
    if target.on_loopback:
        # Ray otherwise turns 127.0.0.1 into this machine's outward address; read by Ray at
        # import time, so it only takes effect when Ray is first imported in this process
        env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    if not target.auto:
        env["RAY_gcs_server_port_wait_time_s"] = "1"
        env["RAY_py_gcs_connect_timeout_s"] = str(GCS_JOIN_TIMEOUT_S)
    return env


def worker_environment() -> dict[str, str]:
    env = {"OMP_NUM_THREADS": "1"}  # one BLAS thread per trial: no oversubscribed cores
    env |= {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
    return env


@contextlib.contextmanager
def _environ_defaults(values: dict[str, str]) -> Iterator[None]:
    """Set the variables not already set; put the environment back afterwards."""
    added = [k for k in values if k not in os.environ]
    for k in added:
        os.environ[k] = values[k]
    try:
        yield
    finally:
        for k in added:
            os.environ.pop(k, None)


def check_reachable(target: RayTarget, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """A TCP connection to the head within ``timeout_s``, before ``ray.init`` (which waits
    minutes for an address where nothing answers)."""
    assert target.host is not None and target.port is not None
    try:
        with socket.create_connection((target.host, target.port), timeout=timeout_s):
            pass
    except OSError as e:
        why = "timed out" if isinstance(e, TimeoutError) else (e.strerror or str(e))
        raise RayUnavailableError(
            f"--ray {target.text}: no Ray head reachable at {target.address} ({why} within "
            f"{timeout_s:g} s); {VALID_FORMS}"
        ) from None


@dataclass
class RaySession:
    """A connected Ray (see :func:`ray_session`); :meth:`run` runs trials on it."""

    target: RayTarget
    cpus: int
    max_in_flight: int | None = None  # --jobs with a cluster: trials submitted at once

    def describe(self) -> str:
        where = (
            "a local Ray instance"
            if self.target.auto
            else f"the Ray cluster at {self.target.address}"
        )
        return f"ray: {where}, {self.cpus} CPU{'s' if self.cpus != 1 else ''}"

    def run(
        self,
        run_one: Callable[..., dict[str, Any]],
        todo: Sequence[Any],
        profiles: dict[str, dict[str, Any]],
        keep: Callable[[dict[str, Any]], None],
    ) -> None:
        """``run_one(trial, profile)`` as one Ray task per trial; ``keep(record)`` in the
        driver as each finishes (``ray.wait``), so the progress bar moves as trials end. The
        caller orders the records by key, so the table does not depend on that order."""
        import ray

        remote = ray.remote(num_cpus=1, max_retries=TRIAL_RETRIES)(run_one)
        shared = {task: ray.put(p) for task, p in profiles.items()}
        queue = list(todo)[::-1]
        limit = self.max_in_flight or len(queue) or 1
        pending: list[Any] = []
        try:
            while queue or pending:
                while queue and len(pending) < limit:
                    t = queue.pop()
                    pending.append(remote.remote(t, shared[t.task]))
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    keep(ray.get(ref))
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise


@contextlib.contextmanager
def ray_session(target: RayTarget, jobs: int | None = None) -> Iterator[RaySession]:
    """Start (``auto``) or join (``HOST:PORT``) Ray; shut it down (and, for ``auto``, remove
    its temporary folder) on the way out. Raises :class:`RayUnavailableError` before any
    trial when that fails."""
    require_ray()
    with _environ_defaults(driver_environment(target)):
        if not target.auto:
            check_reachable(target)
        import ray

        if ray.is_initialized():
            raise RayUnavailableError(
                "--ray: Ray is already initialised in this process; call ray.shutdown() first"
            )
        temp_dir = None
        common: dict[str, Any] = {
            "log_to_driver": False,
            "logging_level": logging.WARNING,
            "runtime_env": {"env_vars": worker_environment()},
        }
        try:
            if target.auto:
                cpus = jobs or os.cpu_count() or 1
                # short: Ray's socket paths under it must stay within the 107-byte limit
                temp_dir = tempfile.mkdtemp(
                    prefix="costream-ray-", dir="/tmp" if os.path.isdir("/tmp") else None
                )
                ray.init(
                    address="local",
                    num_cpus=cpus,
                    include_dashboard=False,
                    object_store_memory=AUTO_OBJECT_STORE_BYTES,
                    _temp_dir=temp_dir,
                    **common,
                )
            else:
                ray.init(address=target.address, **common)
                cpus = int(ray.cluster_resources().get("CPU", 0))
        except (ConnectionError, RuntimeError, ValueError, TimeoutError) as e:
            with contextlib.suppress(Exception):
                ray.shutdown()
            if temp_dir:
                shutil.rmtree(temp_dir, ignore_errors=True)
            what = "start a local Ray instance" if target.auto else "join a Ray cluster there"
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise RayUnavailableError(
                f"--ray {target.text}: could not {what} ({first}); {VALID_FORMS}"
            ) from None
        try:
            yield RaySession(target, cpus, None if target.auto else jobs)
        finally:
            ray.shutdown()
            if temp_dir:
                shutil.rmtree(temp_dir, ignore_errors=True)
