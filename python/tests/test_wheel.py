"""The wheel as a user gets it: `pip wheel ./python` (what `scripts/setup_python.sh --package`
runs) made one abi3 wheel named posebench6d; pip installs it into a fresh venv, and there it
scores MegaPose's LM-O file to the official ARs."""

import json
import subprocess
import venv

from conftest import MEGAPOSE, ROOT

AR_MSSD = 0.49411764705882344
AR_MSPD = 0.6067128027681661


def test_the_wheel_installs_into_a_fresh_venv_and_scores_megapose(shared, tmp_path):
    wheels = sorted((ROOT / "target/wheels").glob("posebench6d-0.1.0-cp39-abi3-*.whl"))
    assert wheels, "no posebench6d wheel in target/wheels: run bash scripts/setup_python.sh --package"
    fresh = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(fresh)
    python = fresh / "bin/python"
    # numpy, its one dependency, comes from PyPI (or pip's cache).
    subprocess.run(
        [python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", wheels[-1]],
        check=True,
    )
    script = (
        "import json, sys, importlib.metadata as m, posebench6d\n"
        "r = posebench6d.evaluate(sys.argv[1], sys.argv[2])\n"
        "print(json.dumps({'dist': m.version('posebench6d'), 'file': posebench6d.__file__,"
        " 'ar_mssd': r['bop19']['ar_mssd'], 'ar_mspd': r['bop19']['ar_mspd']}))\n"
    )
    # From the temporary folder, so that python/ of this checkout is not on the path.
    out = subprocess.run(
        [python, "-c", script, shared / "lmo", shared / MEGAPOSE],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    got = json.loads(out.stdout)
    assert got["dist"] == "0.1.0"
    assert str(fresh) in got["file"], got["file"]
    assert (got["ar_mssd"], got["ar_mspd"]) == (AR_MSSD, AR_MSPD)
    # The other project's name is not taken: nothing called posebench is installed.
    other = subprocess.run([python, "-c", "import posebench"], capture_output=True, cwd=tmp_path)
    assert other.returncode != 0
