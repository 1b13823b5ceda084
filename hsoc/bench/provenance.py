"""Which code a bench measured: the package version, the git commit, uncommitted changes.

A result records it (``meta.code``); a bench takes it when it starts and checks it again at its
end (:func:`code_at_start_and_end`), since a run whose code changed under it is not a result.
"""

from __future__ import annotations

import subprocess
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: The folders whose code a bench runs: a change anywhere else (docs, tests) is not a change to
#: what was measured.
CODE_DIRS = ("controller", "server", "client", "protocol", "web", "hsoc")


def code_version() -> dict[str, Any]:
    """The package version and, in a git checkout, the commit, whether the code it runs
    (:data:`CODE_DIRS`) differs from it (``dirty``) and a digest of that difference."""
    import hashlib
    from importlib.metadata import PackageNotFoundError, version

    try:
        out: dict[str, Any] = {"package": version("hsoc")}
    except PackageNotFoundError:
        out = {"package": None}
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        )
        if head.returncode == 0:
            out["commit"] = head.stdout.strip()
            diff = subprocess.run(
                ["git", "-C", str(root), "diff", "HEAD", "--", *CODE_DIRS],
                capture_output=True,
                timeout=10,
            )
            out["dirty"] = bool(diff.stdout.strip())
            if out["dirty"]:
                out["diff_sha256"] = hashlib.sha256(diff.stdout).hexdigest()[:16]
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def code_at_start_and_end(start: Mapping[str, Any]) -> dict[str, Any]:
    """The code version taken when a bench started, marked ``changed_during_run`` when the
    checkout's commit or changes differ at its end (a run that mixed code is not a result)."""
    end = code_version()
    out = dict(start)
    if {k: start.get(k) for k in ("commit", "dirty")} != {
        k: end.get(k) for k in ("commit", "dirty")
    }:
        out["changed_during_run"] = True
    return out
