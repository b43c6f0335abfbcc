"""espsim installs one top-level import package, ``espsim`` (issue 12, item 5): beside PyPI's
``dbc`` and ``ecu`` distributions, which install top-level ``dbc/`` and ``ecu/``, both work."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from importlib import metadata
from pathlib import Path

import pytest

TOP_LEVEL = ("dbc", "ecu", "plant", "hil")


def test_the_distribution_installs_only_the_espsim_namespace() -> None:
    files = metadata.files("espsim") or []
    tops = {f.parts[0] for f in files if f.suffix in (".py", ".so", ".pth") and len(f.parts) > 1}
    tops |= {
        f.parts[0] for f in files if len(f.parts) > 1 and not f.parts[0].endswith(".dist-info")
    }
    tops -= {"..", "__pycache__"}  # the console script lives in bin/
    # an editable install has no package files, only its finder and .pth
    assert tops <= {"espsim"}, tops
    for top in TOP_LEVEL:
        assert top not in tops


def test_entry_points_name_modules_in_the_namespace() -> None:
    eps = metadata.distribution("espsim").entry_points
    values = {ep.group: ep.value for ep in eps}
    assert values["console_scripts"] == "espsim.hil.cli:main"
    assert values["pytest11"] == "espsim.hil.testing.pytest_plugin"


@pytest.mark.parametrize(("name", "version"), [("dbc", "0.3.1"), ("ecu", "0.5")])
@pytest.mark.processes
def test_espsim_works_beside_a_distribution_of_a_top_level_name(
    tmp_path: Path, name: str, version: str
) -> None:
    target = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "--quiet", "--target", str(target)]
    install = subprocess.run(
        [*pip, f"{name}=={version}"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    if install.returncode != 0 and "No matching distribution" in install.stderr:
        pytest.skip(f"{name}=={version} is not reachable from this machine's package index")
    assert install.returncode == 0, install.stderr
    code = (
        f"import json, {name}, espsim.dbc, espsim.ecu.esp; "
        f"from espsim.dbc import Codec; Codec(); "
        f"print(json.dumps([{name}.__file__, espsim.dbc.__file__]))"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    theirs, ours = json.loads(out.stdout)
    assert Path(theirs).is_relative_to(target)  # `import dbc` is PyPI's
    assert not Path(ours).is_relative_to(target)  # `import espsim.dbc` is ours
