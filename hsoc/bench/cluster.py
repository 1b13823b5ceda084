"""Sweeps on a Dask cluster: ``hsoc bench navigate --cluster tcp://scheduler:8786``.

Why Dask (``distributed``) and not Ray: it is pure Python (no 100 MB binary wheel), its
scheduler and workers are the same ``pip install`` on every machine, a local two-worker cluster
starts in about a second (which is what the tests use), and an existing cluster is one address.
Install it with ``pip install 'hsoc[cluster]'``. Every worker needs hsoc installed; worlds travel
with the tasks (:func:`share`), so workers need no copy of the world files::

    with connect("tcp://127.0.0.1:8786") as client:
        out = map_ordered(client, fn, items)                  # [fn(x) for x in items]
        refs = share(client, {"barn-0": world})               # once to every worker
        out = map_with(client, fn2, [(refs["barn-0"], cell)]) # [fn2(world, cell)]
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

#: How long (s) to wait for the scheduler before giving up with a clear error.
CONNECT_TIMEOUT_S = 10


def _distributed() -> Any:
    try:
        import distributed
    except ImportError:
        raise ImportError(
            "--cluster needs Dask's distributed package: pip install 'hsoc[cluster]'"
        ) from None
    return distributed


@contextmanager
def connect(address: str, timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Any]:
    """A Dask client of the scheduler at ``address``, closed on exit; ConnectionError if none
    answers within ``timeout`` seconds."""
    distributed = _distributed()
    try:
        client = distributed.Client(address, timeout=timeout)
    except (OSError, TimeoutError) as e:
        raise ConnectionError(f"no Dask scheduler at {address}: {e}") from None
    try:
        yield client
    finally:
        client.close()


def map_ordered(client: Any, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]`` on the cluster, in order."""
    futures = client.map(fn, list(items), pure=False)
    return list(client.gather(futures))


def share(client: Any, objects: Mapping[str, Any]) -> dict[str, Any]:
    """Send each object to every worker once; refs to pass as task arguments."""
    names = list(objects)
    futures = client.scatter([objects[n] for n in names], broadcast=True)
    return dict(zip(names, futures, strict=True))


def map_with(
    client: Any,
    fn: Callable[..., Any],
    arg_tuples: Sequence[tuple[Any, ...]],
    progress: Callable[[int, int], None] | None = None,
) -> list[Any]:
    """``[fn(*args) for args in arg_tuples]`` on the cluster, in order, with progress."""
    distributed = _distributed()
    futures = [client.submit(fn, *args, pure=False) for args in arg_tuples]
    index = {f.key: i for i, f in enumerate(futures)}
    out: list[Any] = [None] * len(futures)
    total = len(futures)
    if progress is not None:
        progress(0, total)
    for done, fut in enumerate(distributed.as_completed(futures), 1):
        out[index[fut.key]] = fut.result()
        if progress is not None:
            progress(done, total)
    return out
