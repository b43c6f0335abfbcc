"""The architecture holds (issue 12): small modules in hil/, the plant and the ECU wired in one
place, the pytest plugin cheap. Read from the installed espsim package's sources."""

from __future__ import annotations

import re
from pathlib import Path

import espsim.hil

HIL = Path(espsim.hil.__file__).parent
MAX_LINES = 400


def _modules() -> list[Path]:
    return sorted(p for p in HIL.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_module_in_hil_is_over_400_lines() -> None:
    sizes = {str(p.relative_to(HIL)): len(p.read_text().splitlines()) for p in _modules()}
    assert len(sizes) > 40  # the rooms are there
    assert {name: n for name, n in sizes.items() if n > MAX_LINES} == {}


def test_the_plant_and_the_ecu_nodes_are_built_only_by_the_rig() -> None:
    # the bench's no-CAN baseline borrows a plant node for its sensor models, on purpose
    allowed = {"EcuNode": {"loop/rig.py"}, "PlantNode": {"loop/rig.py", "bench/lockstep.py"}}
    for node, places in allowed.items():
        built = {
            str(p.relative_to(HIL)) for p in _modules() if re.search(rf"\b{node}\(", p.read_text())
        }
        assert built <= places, f"{node} built outside the rig: {sorted(built - places)}"
        assert "loop/rig.py" in built


def test_every_room_is_a_package_with_a_docstring() -> None:
    for room in ("bus", "loop", "scenarios", "report", "testing", "bench", "commands", "campaign"):
        init = HIL / room / "__init__.py"
        assert init.is_file(), room
        assert init.read_text().lstrip().startswith('"""'), room
