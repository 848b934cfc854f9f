"""Shared fixtures: synthetic run files and a headless Chromium driven by Playwright."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

# One BLAS/OpenMP thread per test process, set before numpy is first imported (by _runs below;
# xdist's workers inherit it): with `-n 2` on two cores, OpenBLAS's own threads oversubscribe
# the cores and spin (a 5500x21 SVD of `ioext identify`'s least squares took 0.3 s instead of
# 4 ms on a loaded machine). A user's own runs keep their threads.
for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")

import pytest  # noqa: E402
from _runs import write_run  # noqa: E402
from _wheel import build_wheel, install_wheel  # noqa: E402

CHROMIUM_ARGS = [
    "--no-sandbox",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]


@pytest.fixture(scope="session")
def run_pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two synthetic Scenario-2-like run files (12 s at 200 Hz): Quad-IO and Quad."""
    folder = tmp_path_factory.mktemp("runs")
    return (write_run(folder / "quad_io.npz", controller="quad-io"),
            write_run(folder / "quad.npz", controller="quad", phase=1.0))


@pytest.hookimpl(tryfirst=True)          # before xdist reads the xdist_group marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Modules holding a long test (marked ``slow``) run first, in their own order, so that the
    two workers of ``make test`` (``-n 2 --dist loadgroup``) end together instead of one
    finishing a long test alone; the tests of the headless Chromium share one worker (one
    browser launch), and so do the tests of the installed wheel (one build)."""
    for item in items:
        if item.get_closest_marker("browser"):
            item.add_marker(pytest.mark.xdist_group("chromium"))
        elif "wheel" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("wheel"))
    long_modules = {item.module for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.module not in long_modules)        # a stable sort


@pytest.fixture(scope="session")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel of the source tree (built once per session and worker; the tests using it
    share one worker)."""
    return build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.fixture(scope="session")
def wheel_venv(wheel: Path) -> Path:
    """A fresh venv with :func:`wheel` installed (``tests/_wheel.py`` says how)."""
    return install_wheel(wheel, wheel.parents[1])


def chromium_path() -> str | None:
    """Debian's chromium (installed by ``make browser``), or ``None``."""
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.fixture(scope="session")
def browser():
    """A headless Chromium (software WebGL) through Playwright; skips when none can be found."""
    executable = chromium_path()
    if executable is None:
        pytest.skip("no chromium on PATH: `make browser` installs Debian's chromium "
                    "(needs root and apt-get); Playwright's own download does not work offline")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with sync_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=executable, headless=True,
                                              args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture(autouse=True, scope="session")
def _runs_dir(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Commands run without ``--out`` write into a temporary folder, not the working directory."""
    from ioext_pin.outputs import RUNS_DIR_ENV

    os.environ[RUNS_DIR_ENV] = str(tmp_path_factory.mktemp("ioext-runs"))


_AUX_ROTOR = """
[[auxiliary_rotors]]
frame = "{frame}"
spin = "ccw"
drag_torque_per_thrust = 0.0
thrust_min = -{limit}
thrust_max = {limit}
"""


@pytest.fixture()
def aux8(tmp_path: Path) -> list[str]:
    """``--set`` overrides flying the bundled Quad-IO (model) and Quad-IO with its tool (plant)
    with +-8 N auxiliary rotors instead of the bundled +-16 N: the limits Scenario 2's wall push
    (up to 13.4 N on aux_y) and a hard kick exceed."""
    files = []
    for parent in ("quad_io", "quad_io_tool"):
        path = tmp_path / f"{parent}_aux8.toml"
        path.write_text(f'extends = "{parent}"\nname = "{parent}, +-8 N auxiliary rotors"\n'
                        + "".join(_AUX_ROTOR.format(frame=f, limit=8.0)
                                  for f in ("aux_x", "aux_y")))
        files.append(path)
    return ["--set", f"platform={files[0]}", "--set", f"plant={files[1]}"]
