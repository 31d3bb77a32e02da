"""A regular (non-editable) install behaves as a clone: the wheel carries the files the
package reads at run time, and the installed package finds them without the source tree."""

import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: top-level folders the wheel is not built from (virtualenv, caches, git, tests, samples)
_TOP = {".venv", ".git", "build", "site", ".pytest_cache", ".mypy_cache", ".ruff_cache",
        "tests", "data", "benchmarks", "docs"}


def _skip(folder, names):
    """copytree's ignore: the top-level folders above, and caches at every level."""
    top = Path(folder) == ROOT
    return [n for n in names if (top and n in _TOP) or n == "__pycache__"
            or n.endswith(".egg-info")]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """The project built into a wheel from a copy of its tree and installed (without its
    dependencies, which this interpreter has) into a directory of its own."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=_skip)
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(dist), str(src)], check=True)
    wheels = list(dist.glob("ipwec-*.whl"))
    assert len(wheels) == 1, wheels
    site = tmp / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheels[0])],
                   check=True)
    return site, wheels[0]


def _run_installed(site: Path, code: str) -> str:
    """Run ``code`` with the installed copy first on the path, from a directory with no
    source tree, and return what it printed."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=site.parent,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin",
                              "NUMBA_CACHE_DIR": str(site.parent / "numba")},
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


@pytest.mark.slow
def test_the_wheel_carries_the_detection_limits(installed):
    import zipfile

    names = zipfile.ZipFile(installed[1]).namelist()
    assert "model/gap/data/detection_limits.json" in names
    assert "model/gap/data/detection_predicted.json" in names


@pytest.mark.slow
def test_an_installed_package_reads_the_limits_a_clone_reads(installed):
    from model.gap.selfcheck.limits import detection_limits, limit_factor, predicted_factors

    site, _ = installed
    out = _run_installed(site, """
        import json
        import model
        from model.gap.selfcheck.limits import detection_limits, limit_factor, predicted_factors
        print(model.__file__)
        lim = detection_limits()
        print(json.dumps({"limits": lim, "predicted": predicted_factors(),
                          "factor": limit_factor(lim, "system", ("quadratic_drag", "pendulum"))}))
    """)
    where, doc = out.splitlines()[-2:]
    assert where.startswith(str(site)), f"imported the source tree, not the install: {where}"
    import json

    got = json.loads(doc)
    clone = detection_limits()
    assert clone and got["limits"] == clone
    assert got["predicted"] == predicted_factors()
    factor, source = limit_factor(clone, "system", ("quadratic_drag", "pendulum"))
    assert got["factor"] == [factor, source]
    assert source != "lower end of MAGNITUDES"  # a measured or carried limit, not the fallback
