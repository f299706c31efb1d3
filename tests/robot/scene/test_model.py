import pytest

from kgrl.errors import RobotError
from robot.scene import model


def test_env_var_resolves(monkeypatch, tmp_path):
    d = tmp_path / "franka_emika_panda"
    d.mkdir()
    (d / "panda_nohand.xml").write_text("<mujoco/>")
    monkeypatch.setenv("KGRL_MENAGERIE_PATH", str(tmp_path))
    assert model.panda_xml() == d / "panda_nohand.xml"


def test_bad_env_var_is_a_clear_error(monkeypatch, tmp_path):
    monkeypatch.setenv("KGRL_MENAGERIE_PATH", str(tmp_path))
    with pytest.raises(RobotError, match="KGRL_MENAGERIE_PATH=.*franka_emika_panda"):
        model.find_panda_dir()


def test_no_source_names_both_ways(monkeypatch):
    import builtins

    monkeypatch.delenv("KGRL_MENAGERIE_PATH", raising=False)
    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("robot_descriptions"):
            raise ImportError("no robot_descriptions here")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(RobotError, match="KGRL_MENAGERIE_PATH.*robot_descriptions"):
        model.find_panda_dir()
