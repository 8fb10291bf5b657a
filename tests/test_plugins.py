"""`--predictor MODULE:NAME` plug-ins: every way a plug-in can fail is one PredictorError naming it."""

from __future__ import annotations

import numpy as np
import pytest

from roguesim.predictor import PredictorError
from roguesim.predictor.plugins import load_predictor, load_predictors, run_predictor
from roguesim.predictor.windows import Windows

PLUGINS = """
import sys
import numpy as np

class Good:
    def predict(self, windows, steps):
        return np.repeat(windows.history[:, -1:, :], steps, axis=1)

class NeedsArgs:
    def __init__(self, scale):
        self.scale = scale
    def predict(self, windows, steps):
        return None

class InitFails:
    def __init__(self):
        raise RuntimeError("no model file")

class Exits:
    def predict(self, windows, steps):
        sys.exit(0)

class Raises:
    def predict(self, windows, steps):
        raise KeyError("speed")

class Strings:
    def predict(self, windows, steps):
        return [["a", "b"]]

class Ragged:
    def predict(self, windows, steps):
        return [[1.0, 2.0], [3.0]]

class NotCallable:
    predict = 3

good = Good()
"""


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "my_plugins.py").write_text(PLUGINS)
    (tmp_path / "broken_import.py").write_text("import numpy as np\nraise ValueError('bad config')\n")
    (tmp_path / "exits_on_import.py").write_text("import sys\nsys.exit(3)\n")
    (tmp_path / "other_plugins.py").write_text(PLUGINS)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def _windows(n: int = 3) -> Windows:
    t = np.arange(60) * 0.05
    hist = np.stack([np.stack([10.0 * t + k, np.zeros_like(t)], axis=-1) for k in range(n)])
    return Windows(history=hist, future=np.zeros((n, 100, 2)), track_index=np.arange(n), tracks=[], dt=0.05)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("my_plugins", "expected 'module:name'"),
        (".my_plugins:Good", "relative module names are not supported"),
        ("no_such_module_xyz:Good", "cannot import 'no_such_module_xyz' (ModuleNotFoundError"),
        ("broken_import:Good", "cannot import 'broken_import' (ValueError: bad config)"),
        ("exits_on_import:Good", "cannot import 'exits_on_import' (it called sys.exit(3))"),
        ("my_plugins:Missing", "module 'my_plugins' has no 'Missing'"),
        ("my_plugins:NeedsArgs", "NeedsArgs() failed (TypeError"),
        ("my_plugins:InitFails", "InitFails() failed (RuntimeError: no model file)"),
        ("my_plugins:NotCallable", "has no callable predict(windows, steps) method"),
    ],
)
def test_a_plugin_that_cannot_be_loaded_is_one_line_naming_it(plugins, spec, message):
    with pytest.raises(PredictorError) as info:
        load_predictor(spec)
    text = str(info.value)
    assert text.startswith(f"predictor {spec!r}: ")
    assert message in text
    assert "\n" not in text


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("Exits", "predict() failed: it called sys.exit(0)"),
        ("Raises", "predict() failed: KeyError: 'speed'"),
        ("Strings", "predict() returned list, expected an array of numbers of shape (3, 100, 2)"),
        ("Ragged", "predict() returned list, expected an array of numbers"),
        ("NeedsArgs", "predict() returned NoneType"),
    ],
)
def test_a_plugin_that_fails_while_predicting_is_one_line_naming_it(plugins, name, message):
    import my_plugins  # type: ignore[import-not-found]

    obj = getattr(my_plugins, name)
    obj = obj.__new__(obj)  # skip constructors here: this test is about predict()
    with pytest.raises(PredictorError) as info:
        run_predictor(name, obj, _windows(), 100)
    assert str(info.value).startswith(f"predictor {name!r}: ")
    assert message in str(info.value)


def test_a_good_plugin_is_loaded_and_its_positions_come_back_checked(plugins):
    name, obj = load_predictor("my_plugins:Good")
    assert name == "Good"
    out = run_predictor(name, obj, _windows(), 100)
    assert out.shape == (3, 100, 2)
    assert np.allclose(out[:, 0, 0], [29.5, 30.5, 31.5])
    name, instance = load_predictor("my_plugins:good")  # an instance is used as it is
    assert name == "good" and run_predictor(name, instance, _windows(), 10).shape == (3, 10, 2)


def test_two_plugins_under_one_name_are_refused_not_scored_once(plugins):
    with pytest.raises(PredictorError, match="the name 'Good' is already taken by 'my_plugins:Good'"):
        load_predictors(["my_plugins:Good", "other_plugins:Good"])
    assert set(load_predictors(["my_plugins:Good", "my_plugins:good"])) == {"Good", "good"}


def test_a_plugin_in_the_working_directory_is_found_as_python_m_would(tmp_path, monkeypatch):
    import sys

    (tmp_path / "here_models.py").write_text(PLUGINS)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    name, obj = load_predictor("here_models:Good")
    assert name == "Good" and str(tmp_path) not in sys.path  # found, and sys.path left as it was
