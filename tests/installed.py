"""The suite as a user installs it: a wheel built from this source (not an editable install) in a
fresh virtual environment, used from a folder outside the checkout.

The wheel's dependencies are not downloaded again: the fresh environment sees the test
environment's packages through a path file (the editable install of this checkout there is not on
its path: that environment's own path files are not read). So what is tested is the package: its
data (suite files, configs, experts, the published measurements), its entry points, and where it
writes.
"""

import os
import subprocess
import sys
import sysconfig
import venv
from dataclasses import dataclass
from pathlib import Path

from suites.locations import checkout


@dataclass(frozen=True)
class Installed:
    python: Path  # the fresh environment's interpreter
    work: Path  # a folder outside the checkout, the commands' working folder

    def run(self, *args, timeout=600) -> subprocess.CompletedProcess:
        """``python ARGS`` of the installed copy, in ``work``, with none of the checkout on its path."""
        env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RLBNK_SUITE_RESULTS")}
        return subprocess.run([str(self.python), *args], cwd=self.work, env=env, capture_output=True, text=True,
                              timeout=timeout)

    def suites(self, *args, timeout=600) -> subprocess.CompletedProcess:
        return self.run("-m", "suites", *args, timeout=timeout)


def install(base: Path) -> Installed:
    """``pip wheel`` of the checkout, installed with ``pip --python`` into a fresh venv under ``base``."""
    wheels = base / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                    str(wheels), str(checkout())], check=True, cwd=base, timeout=300)
    env_dir = base / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "test-dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    wheel = next(wheels.glob("rlbnk_suite-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q", str(wheel)],
                   check=True, cwd=base, timeout=300)
    work = base / "elsewhere"
    work.mkdir()
    return Installed(python, work)
