"""Every registered preset through the command line's protocol (`cli._adapters`):
its factory, case keys, actuation, report, sampling and drawing, and one end-to-end
`jaxcontinuum solve` of two sampled cases (slow: one compilation per preset)."""

import json

import numpy as np
import pytest

from jaxcontinuum.cli import main
from jaxcontinuum.cli._adapters import ADAPTERS

NAMES = sorted(ADAPTERS)


@pytest.mark.parametrize("name", NAMES)
def test_preset_protocol(name):
    preset = ADAPTERS[name]
    assert preset.name == name and preset.summary
    robot = preset.build()
    if preset.model_type is not None:
        assert isinstance(robot, preset.model_type)
    keys = [k.name for k in preset.case_keys]
    assert len(set(keys)) == len(keys)
    assert preset.jacobian_key is None or preset.jacobian_key in keys
    for k in preset.case_keys:
        assert k.unit and k.help and k.length(robot) >= 1
        assert not k.scalar or k.length(robot) == 1
    # Every robot can be swept (`jaxcontinuum workspace`).
    assert preset.sample is not None and preset.sample_help
    if preset.sample is not None:
        a = preset.sample(robot, 5, 0)
        b = preset.sample(robot, 5, 0)
        assert set(a) == set(keys)
        for key in preset.case_keys:
            shape = (5,) if key.scalar else (5, key.length(robot))
            assert np.shape(a[key.name]) == shape, key.name
            np.testing.assert_array_equal(a[key.name], b[key.name])  # reproducible
            if key.minimum is not None:
                assert np.all(np.asarray(a[key.name]) >= key.minimum)


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_preset_solves_through_the_cli(name, tmp_path):
    preset = ADAPTERS[name]
    robot = preset.build()
    cases = preset.sample(robot, 2, 1)
    doc = {
        "cases": [
            {
                k.name: (float(cases[k.name][i]) if k.scalar else np.asarray(cases[k.name][i]).tolist())
                for k in preset.case_keys
            }
            for i in range(2)
        ]
    }
    path = tmp_path / "cases.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "results.json"
    # Without --jacobian: its compilation per robot would double this test's time; the
    # IFT Jacobian through the CLI is checked against finite differences on rao2021
    # (tests/cli/test_cli.py) and each model's actuation Jacobian in its own tests.
    args = ["solve", name, "-i", str(path), "-o", str(out)]
    assert main(args) == 0
    results = json.loads(out.read_text())["results"]
    assert len(results) == 2
    for r in results:
        for key in ("tip_position", "tip_rotation", "disk_positions", "converged", "residual"):
            assert key in r, key
        assert np.shape(r["tip_position"]) == (3,) and np.shape(r["tip_rotation"]) == (3, 3)
        assert np.shape(r["disk_positions"])[-1] == 3
        assert r["converged"] is True, (name, r["residual"])
        R = np.asarray(r["tip_rotation"])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
