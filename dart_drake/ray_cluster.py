"""The Ray cluster that ``--backend ray`` runs on: a local Ray, or one joined at
``--ray-address``.

`dart-drake sweep` (Ray tasks) and `dart-drake train` (Ray actors) both start or join it
through `ray_session`, so a missing ``ray`` package or an address nobody answers at is one
`ConfigError` line before anything runs: Ray's own join retries for minutes on a
``HOST:PORT`` where no cluster listens. Every node of a joined cluster needs dart_drake
installed; the workers receive everything else (scenario text, settings) from the driver.
"""

import contextlib
import importlib.util
import socket

from dart_drake.scenario import ConfigError

BACKENDS = ("local", "ray")
#: Seconds a ``HOST:PORT`` address may take to accept a TCP connection.
CONNECT_TIMEOUT_S = 5.0


def check_ray_installed() -> None:
    """Raises `ConfigError` when the ``ray`` package is not installed."""
    if importlib.util.find_spec("ray") is None:
        raise ConfigError("--backend ray needs the 'ray' package: pip install "
                          "'dart_drake[ray]'")


def _host_port(address: str) -> tuple[str, int] | None:
    """(host, port) of ``HOST:PORT`` or ``ray://HOST:PORT``; None for other forms (``auto``,
    ``local``, ...), which `ray.init` judges itself."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def check_ray_address(address: str) -> None:
    """Raises `ConfigError` unless something accepts TCP connections at a ``HOST:PORT``
    address (within `CONNECT_TIMEOUT_S`). Other forms pass unchecked."""
    target = _host_port(address)
    if target is None:
        return
    try:
        socket.create_connection(target, timeout=CONNECT_TIMEOUT_S).close()
    except OSError as e:
        reason = e.strerror or type(e).__name__
        raise ConfigError(f"cannot start or join Ray (--ray-address {address!r}): nothing "
                          f"answers at {target[0]}:{target[1]} ({reason})") from e


@contextlib.contextmanager
def ray_session(address: str, num_cpus: int):
    """Runs the block with Ray up and yields the ``ray`` module.

    Args:
        address: The cluster to join (``HOST:PORT``, ``ray://HOST:PORT``, ``auto``); ""
            starts a local Ray with `num_cpus` CPUs, no dashboard and its workers at the
            driver's priority (nice 0, not Ray's 15).
        num_cpus: The local Ray's CPUs (ignored when joining).

    A Ray this process had already initialised is used as it is and left running;
    otherwise Ray is shut down when the block ends.

    Raises:
        ConfigError: ``ray`` is not installed, or Ray cannot be started or joined.
    """
    check_ray_installed()
    import ray
    owns_ray = not ray.is_initialized()
    if owns_ray:
        check_ray_address(address)
        try:
            if address:
                ray.init(address=address, log_to_driver=False)
            else:
                # Ray nices its workers to 15; on a machine doing anything else they
                # then starve (a 0.3 s gimbal episode built in 99 s beside a running
                # sweep), where the local backend's processes take their share.
                ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False,
                         _system_config={"worker_niceness": 0})
        except (ConnectionError, RuntimeError, ValueError) as e:
            raise ConfigError(f"cannot start or join Ray (--ray-address {address!r}): "
                              f"{e}") from e
    try:
        yield ray
    finally:
        if owns_ray:
            ray.shutdown()
