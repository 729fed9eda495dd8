"""Every command and code block of the README runs as written.

The README's fenced blocks are extracted here and run, in order, in one fresh temporary folder
that holds a link to the repository's ``examples/`` (the README's commands run from a
clone's top folder):

* ``sh`` blocks (in the README's order, in one folder: the robot's commands use the venv the
  block before them installs): each line is one shell command (``#`` starts a comment), run with the
  test's virtual environment first on ``PATH`` so that ``omnikick`` is this checkout's; a
  line ending in ``&`` runs in the background until the block's other lines are done.
  ``~/omnikick-venv`` (the README's robot install) is a fresh virtual environment in a
  temporary ``HOME``, and ``./omnikick`` a copy of this repository.
* ``python`` blocks: run with this interpreter.
* LoLA's socket: a command or block that talks to a robot (``/tmp/robocup``, LoLA's own
  path) gets a simulated one, ``omnikick lola serve``, on that path.

The quick start's two commands install the package into ``.venv`` of a fresh clone; CI
(``.ci/run``) runs them as written, and :func:`test_ci_runs_the_quick_start_as_written`
checks that it does.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
LOLA_SOCKET = "/tmp/robocup"
TIMEOUT_S = 600


def blocks() -> list[tuple[str, str, str]]:
    """(section heading, language, text) of every fenced block of the README, in order."""
    out, section = [], ""
    lines = README.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            section = line.lstrip("#").strip()
        if line.startswith("```"):
            lang = line[3:].strip()
            j = i + 1
            while not lines[j].startswith("```"):
                j += 1
            out.append((section, lang, "\n".join(lines[i + 1:j]) + "\n"))
            i = j
        i += 1
    return out


def quick_start() -> list[str]:
    """The quick start's commands."""
    return [text.strip() for section, lang, text in blocks() if section == "Quick start" and lang == "sh"]


def runnable() -> list[tuple[str, str, str]]:
    return [(s, lang, text) for s, lang, text in blocks() if lang in ("sh", "python") and s != "Quick start"]


def _ids() -> list[str]:
    seen: dict[str, int] = {}
    ids = []
    for section, lang, _ in runnable():
        key = re.sub(r"\W+", "-", section.lower()).strip("-") + f"-{lang}"
        seen[key] = seen.get(key, 0) + 1
        ids.append(key if seen[key] == 1 else f"{key}-{seen[key]}")
    return ids


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    """One folder for the whole README, in order: a later block may use what an earlier one made."""
    folder = Path(tempfile.mkdtemp(prefix="omnikick-readme-"))
    (folder / "examples").symlink_to(REPO / "examples")
    (folder / "home").mkdir()
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


def _env(folder: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    env["HOME"] = str(folder / "home")
    return env


def _lola_robot(env: dict[str, str]) -> subprocess.Popen[str]:
    """``omnikick lola serve`` on LoLA's path, for the README's robot commands."""
    if os.path.exists(LOLA_SOCKET):
        os.unlink(LOLA_SOCKET)  # a stale socket of an earlier run (nothing listens on a path we may bind)
    return subprocess.Popen([sys.executable, "-m", "omnikick.cli", "lola", "serve", "--socket", LOLA_SOCKET,
                             "--wait", str(TIMEOUT_S), "--json"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _run_sh(text: str, folder: Path, env: dict[str, str]) -> None:
    background: list[subprocess.Popen[str]] = []
    try:
        for raw in text.splitlines():
            line = raw.split(" #")[0].strip() if not raw.lstrip().startswith("#") else ""
            if not line:
                continue
            if "./omnikick" in line:  # the README's "a copy of this repository"
                subprocess.run(["git", "-C", str(REPO), "worktree", "list"], check=True, capture_output=True)
                shutil.copytree(REPO, folder / "omnikick", ignore=shutil.ignore_patterns(
                    ".venv", ".git", "__pycache__", "*.egg-info", ".pytest_cache", ".mypy_cache", "build"))
            if line.endswith("&"):
                background.append(subprocess.Popen(["bash", "-c", line[:-1]], cwd=folder, env=env,
                                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
                continue
            robot = None
            if "lola stand" in line or "lola kick" in line:
                if not background:  # the command talks to LoLA on the robot: give it a simulated one
                    robot = _lola_robot(env)
            result = subprocess.run(["bash", "-c", line], cwd=folder, env=env, capture_output=True, text=True,
                                    timeout=TIMEOUT_S)
            assert result.returncode == 0, f"{line}\n{result.stdout[-2000:]}\n{result.stderr[-2000:]}"
            assert "Traceback" not in result.stderr, line
            if robot is not None:
                _, err = robot.communicate(timeout=TIMEOUT_S)
                assert robot.returncode == 0, err
        for proc in background:
            _, err = proc.communicate(timeout=TIMEOUT_S)
            assert proc.returncode == 0, err
    finally:
        for proc in background:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)


@pytest.mark.parametrize(("section", "lang", "text"), runnable(), ids=_ids())
def test_readme_block_runs_as_written(section: str, lang: str, text: str, workdir: Path) -> None:
    env = _env(workdir)
    if lang == "sh":
        _run_sh(text, workdir, env)
        return
    robot = _lola_robot(env) if LOLA_SOCKET in text else None
    result = subprocess.run([sys.executable, "-c", text], cwd=workdir, env=env, capture_output=True, text=True,
                            timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr[-3000:]
    if robot is not None:  # the README's own LoLA loop: it kicked the served robot's ball, and nothing fell
        out, err = robot.communicate(timeout=TIMEOUT_S)
        assert robot.returncode == 0, err
        served = json.loads(out)
        assert served["fell"] is False and served["ball_distance_m"] > 2.0 and served["replies"] > 400
        assert served["sensor_packet_bytes"] == [896] and served["invalid_actuator_packets"] == 0


def test_the_readme_has_its_blocks() -> None:
    """The extraction finds the examples (a README reshuffle must not make this test vacuous)."""
    sections = {section for section, _, _ in runnable()}
    assert len(runnable()) >= 5 and "Command line" in sections and "Library" in sections
    assert len(quick_start()) == 2


def test_ci_runs_the_quick_start_as_written() -> None:
    """``.ci/run`` takes the quick start's two commands from the README and runs them, each in a fresh clone."""
    ci = (REPO / ".ci" / "run").read_text(encoding="utf-8")
    assert "readme_quick_start" in ci
    commands = quick_start()
    assert commands[0].startswith("python3 -m venv .venv") and "omnikick kick" in commands[0]
    assert commands[1].startswith("python3 -m venv .venv") and commands[1].endswith("pytest")
    assert not re.search(r"python3\.\d+", " ".join(commands)), "the quick start must not name a minor version"
