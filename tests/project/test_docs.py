"""The record: the docs site builds, its API reference shows every public name, and the
README stays a front page that keeps the two commands CI and users rely on."""

import importlib
import inspect
import os
import pathlib
import re
import shutil
import subprocess
import sys
import types

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# The public surface: the package and the subpackages/modules users import.
PUBLIC_MODULES = (
    "jaxcontinuum",
    "jaxcontinuum.rod",
    "jaxcontinuum.arc",
    "jaxcontinuum.lumped",
    "jaxcontinuum.vertebra",
    "jaxcontinuum.presets",
    "jaxcontinuum.io",
    "jaxcontinuum.plot",
    "jaxcontinuum.export",
)

# The README's two commands, verbatim: `.ci/run` and users run them as written.
MAIN_JOB = "pip install . && jaxcontinuum workspace rao2021 --samples 500 --seed 0 --out out"
TEST_COMMAND = 'pip install ".[test]" && python -m pytest -q -n 2 --dist loadfile tests -m "not slow"'


def _public_names():
    """`(module, name)` of every public function or class: names without a leading
    underscore in each public module's namespace whose object is a class or callable
    defined in jaxcontinuum (re-exported submodules and imported third-party names such as
    `pathlib.Path` excluded). Jitted functions (`eqx.filter_jit`) count as functions."""
    found = []
    for module_name in PUBLIC_MODULES:
        module = importlib.import_module(module_name)
        for name, obj in vars(module).items():
            if name.startswith("_") or isinstance(obj, types.ModuleType):
                continue
            if not (inspect.isclass(obj) or callable(obj)):
                continue
            if not str(getattr(obj, "__module__", "")).startswith("jaxcontinuum"):
                continue
            found.append((module_name, name, obj))
    return found


def _documented_paths():
    """Every dotted path named by a `::: path` directive, or in the `members` list under
    one, in docs/api/*.md."""
    paths = set()
    for page in sorted((ROOT / "docs" / "api").glob("*.md")):
        current = None
        in_members = False
        for line in page.read_text().splitlines():
            directive = re.match(r"^:::\s+([\w.]+)\s*$", line)
            if directive:
                current = directive.group(1)
                paths.add(current)
                in_members = False
                continue
            if current is None:
                continue
            if re.match(r"^\s+members:\s*$", line):
                in_members = True
                continue
            member = re.match(r"^\s+-\s+([\w]+)\s*$", line)
            if in_members and member:
                paths.add(f"{current}.{member.group(1)}")
                continue
            if line.strip() and not line.startswith(" "):
                current, in_members = None, False
    return paths


def _resolve(path):
    """The object a dotted public path names, or `None`."""
    parts = path.split(".")
    for split in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for attr in parts[split:]:
            if not hasattr(obj, attr):
                return None
            obj = getattr(obj, attr)
        return obj
    return None


def test_every_public_name_is_in_the_api_reference():
    paths = _documented_paths()
    assert paths, "no ::: directives found in docs/api/*.md"
    documented = {id(_resolve(p)) for p in paths}
    missing = [
        f"{module}.{name}"
        for module, name, obj in _public_names()
        if f"{module}.{name}" not in paths and id(obj) not in documented
    ]
    assert not missing, (
        f"public names without an API reference entry (add `::: <path>` to a page of docs/api/): {', '.join(missing)}"
    )


def test_api_reference_names_only_public_paths():
    # Private modules move; the reference must name objects by their public path.
    paths = _documented_paths()
    private = sorted(p for p in paths if any(part.startswith("_") for part in p.split(".")))
    assert not private, f"API reference entries through private names: {private}"
    unresolved = sorted(p for p in paths if _resolve(p) is None)
    assert not unresolved, f"API reference entries that do not exist: {unresolved}"


def test_readme_is_a_front_page_with_the_two_commands():
    readme = (ROOT / "README.md").read_text()
    lines = readme.splitlines()
    assert len(lines) < 200, f"README.md has {len(lines)} lines; the front page stays under 200"
    for command in (MAIN_JOB, TEST_COMMAND):
        assert any(line.strip() == command for line in lines), f"README.md lacks the command {command!r}"
    # The two commands come first after the install section.
    headings = [line for line in lines if line.startswith("## ")]
    assert headings[:2] == ["## Install", "## The two commands"], headings[:2]


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path):
    try:
        import mkdocs  # noqa: F401
        import mkdocs_jupyter  # noqa: F401
        import mkdocstrings  # noqa: F401
    except ImportError as e:
        pytest.skip(f"the docs extra is not installed ({e.name}): pip install '.[docs]'")
    site = tmp_path / "site"
    # The build reads the sources statically (griffe), so it needs no compilation.
    result = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert (site / "index.html").exists()
    assert (site / "api" / "equilibrium" / "index.html").exists()
    assert (site / "notebooks" / "takobot" / "index.html").exists()
    shutil.rmtree(site, ignore_errors=True)
