"""The processes that run no controller do not load one: the simulator server, the router, the
dashboard and every ``hsoc`` command line know the controllers' names without importing numba
(``controller.kernels``, about 60 MiB of resident memory per process and 0.3 s of start-up)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _modules_after(code: str) -> set[str]:
    probe = f"{code}\nimport sys\nprint('\\n'.join(sorted(sys.modules)))"
    proc = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return set(proc.stdout.split())


@pytest.mark.parametrize(
    "code",
    [
        "from hsoc import cli; cli.build_parser()",  # every `hsoc ...` command line
        "from hsoc.controller import registry; registry.names()",
        "import hsoc.web.app",  # the dashboard
        "import hsoc.router",
        "from hsoc.server.core import RobotServer; from hsoc.server.simbackend import SimBackend",
    ],
)
def test_no_controller_code_is_loaded_where_none_runs(code: str) -> None:
    loaded = _modules_after(code)
    assert "numba" not in loaded and "hsoc.controller.kernels" not in loaded
    assert "hsoc.controller.cm" not in loaded


def test_building_a_controller_loads_it_and_every_public_name_resolves() -> None:
    loaded = _modules_after(
        "from hsoc import controller\n"
        "from hsoc.controller import registry\n"
        "assert sorted(controller.__all__) == sorted(controller._LAZY)\n"
        "assert all(getattr(controller, n) is not None for n in controller.__all__)\n"
        "assert type(registry.make('cm')).__name__ == 'CoordinationModule'"
    )
    assert {"hsoc.controller.cm", "hsoc.controller.kernels", "numba"} <= loaded


def test_an_unknown_name_is_an_attribute_error_and_an_unknown_controller_a_value_error() -> None:
    from hsoc import controller
    from hsoc.controller import registry

    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        controller.Nope  # noqa: B018
    with pytest.raises(ValueError, match="unknown controller 'bug2'; known: blend, cm"):
        registry.make("bug2")
