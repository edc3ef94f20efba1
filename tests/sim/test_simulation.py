"""The simulation owns its PyBullet client, and PyBullet's own chatter stays out of the
output: its build-time banner on import and its ``argv[0]=`` line per client, but not the
native messages that report real problems."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from mldenv.sim.simulation import Simulation, quiet_native_output


def run(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_importing_and_connecting_print_nothing() -> None:
    out = run(
        """
        import mldenv
        from mldenv.sim.simulation import Simulation
        for _ in range(3):
            Simulation().close()
        print("done")
        """
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout == "done\n"
    assert "pybullet build time" not in out.stderr and "argv[0]" not in out.stderr
    assert out.stderr == ""


def test_native_messages_about_real_problems_still_show() -> None:
    out = run(
        """
        from mldenv.sim.simulation import Simulation
        sim = Simulation()
        try:
            sim.client.loadURDF("/no/such/file.urdf")
        except Exception as e:
            print("raised:", e)
        """
    )
    assert "raised: Cannot load URDF file." in out.stdout
    assert "/no/such/file.urdf' not found" in out.stdout + out.stderr


def test_what_native_code_prints_in_the_block_comes_out_after_it(
    capfd: pytest.CaptureFixture[str],
) -> None:
    import os

    with pytest.raises(RuntimeError), quiet_native_output():
        os.write(1, b"argv[0]=\nkept on stdout\n")
        os.write(2, b"pybullet build time: today\nkept on stderr\n")
        raise RuntimeError("the block failed")
    out, err = capfd.readouterr()
    assert out == "kept on stdout\n" and err == "kept on stderr\n"


def test_a_closed_simulation_refuses_to_step() -> None:
    sim = Simulation()
    sim.close()
    with pytest.raises(RuntimeError, match="closed"):
        sim.step()
    sim.close()
