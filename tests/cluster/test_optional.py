"""Ray is optional: ``import mldenv`` and every command without ``--ray`` never import it,
and without it the cluster functions say how to install the extra."""

from __future__ import annotations

import subprocess
import sys

#: Run in a fresh interpreter where ``import ray`` fails, as it does without the extra.
WITHOUT_RAY = """
import sys
sys.modules["ray"] = None
import mldenv, mldenv.cli, mldenv.envs, mldenv.learning.experiment, mldenv.cluster
from mldenv.cli import main
for args in (["reproduce", "--ray", "--seeds", "1"], ["train", "--sweep", "seed=0,1"]):
    try:
        main(args)
    except ImportError as e:
        assert 'pip install "mldenv[ray]"' in str(e), e
    else:
        raise AssertionError(f"{args} ran without Ray")
print("ok")
"""


def test_without_ray_the_package_imports_and_the_cluster_names_the_extra() -> None:
    out = subprocess.run(
        [sys.executable, "-c", WITHOUT_RAY], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_the_package_does_not_import_ray() -> None:
    code = "import sys, mldenv, mldenv.cli, mldenv.learning.experiment; print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
