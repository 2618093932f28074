"""What the command line loads before it parses: building the parser (``delaycomp --help``,
``delaycomp design ...``) must not import numpy, nor the heavy libraries that only some commands
need (issue 13: python-control through ``sim`` cost 1.5-2 s of every start). Module-set
assertions in a fresh interpreter; the timing is in bench/startup.py."""

import json
import subprocess
import sys

import pytest

#: Imported only by the commands that use them, never by the parser.
HEAVY = ("numpy", "scipy", "control", "scipy.signal", "scipy.optimize", "matplotlib", "jsbsim", "pandas")


def _probe(code):
    """Run ``code`` in a fresh interpreter; it calls ``mark(label)`` to record which
    :data:`HEAVY` modules are loaded at that point. Returns ``{label: [modules]}``."""
    head = (
        "import json, sys\n"
        "_seen = {}\n"
        f"def mark(label):\n    _seen[label] = sorted(m for m in {list(HEAVY)!r} if m in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", head + code + "\nprint(json.dumps(_seen))\n"],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_parser_and_design_mcfarland_load_no_heavy_module():
    seen = _probe(
        "import contextlib, io\n"
        "import delaycomp.cli as c\n"
        "c.build_parser()\n"
        "mark('build_parser')\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    assert c.main(['design', 'mcfarland', '--delay', '0.1', '--frame', '0.0166667', '--json']) == 0\n"
        "mark('design mcfarland')\n"
    )
    assert seen == {"build_parser": [], "design mcfarland": []}


def test_sim_names_resolve_on_use_and_the_probe_sees_heavy_imports():
    pytest.importorskip("control")
    seen = _probe(
        "import delaycomp.sim as s\n"
        "assert 'AIRCRAFT' in dir(s) and 'fly' in s.__all__\n"
        "import delaycomp.sim.loop as L\n"
        "assert s.fly is L.fly\n"
        "mark('fly')\n"
        "assert s.LTIAircraft.__name__ == 'LTIAircraft'\n"
        "mark('LTIAircraft')\n"
    )
    assert "control" not in seen["fly"]
    assert "control" in seen["LTIAircraft"]  # pulled in by lti_aircraft, on first use
