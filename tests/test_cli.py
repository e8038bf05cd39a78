"""The command line: summaries, resuming, and one-line errors for bad input."""

import json

import trimesh

from simmees.cli import main


def test_config_prints_and_saves(tmp_path, capsys):
    assert main(["config", "--preset", "paper"]) == 0
    assert "frames_per_scene = 800" in capsys.readouterr().out
    from simmees.config import config_to_dict, get_preset, load_config

    saved = 0
    for suffix in (".yaml", ".toml", ".json"):
        out = tmp_path / f"demo{suffix}"
        assert main(["config", "--preset", "demo", "--save", str(out)]) == 0
        assert f"wrote {out}" in capsys.readouterr().out
        assert config_to_dict(load_config(out)) == config_to_dict(get_preset("demo")), suffix
        saved += 1
    assert saved == 3


def test_scenes_write_resume_and_refuse_another_config(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text("[scene]\nmin_objects = 1\nmax_objects = 2\n")
    out = tmp_path / "data"
    args = ["-q", "scenes", "--out", str(out), "--config", str(cfg), "--scenes", "2"]
    assert main(args) == 0
    files = sorted((out / "scenes").glob("scene_*.json"))
    assert [f.name for f in files] == ["scene_000000.json", "scene_000001.json"]
    first = json.loads(files[0].read_text())
    assert first["scene_id"] == 0 and 1 <= len(first["instances"]) + len(first["removed"]) <= 2
    assert "2 scenes" in capsys.readouterr().out

    mtimes = [f.stat().st_mtime_ns for f in files]
    assert main(args) == 0  # resumed: nothing regenerated
    assert "(2 already done)" in capsys.readouterr().out
    assert [f.stat().st_mtime_ns for f in files] == mtimes
    assert not list((out / "scenes").glob("*.tmp*"))

    cfg.write_text("[scene]\nmin_objects = 1\nmax_objects = 3\n")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "another config" in err and "--force" in err
    assert [f.stat().st_mtime_ns for f in files] == mtimes  # nothing lost


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["scenes", "--out", str(tmp_path / "x"), "--scenes", "-1"]) == 2
    assert "--scenes must be a positive number" in capsys.readouterr().err
    missing = str(tmp_path / "no.toml")
    assert main(["scenes", "--out", str(tmp_path / "x"), "--config", missing]) == 2
    assert "cannot read config file" in capsys.readouterr().err
    assert main(["scenes", "--out", str(tmp_path / "x"), "--preset", "huge"]) == 2
    assert "valid presets" in capsys.readouterr().err


def test_objects_import_and_list(tmp_path, capsys):
    src = tmp_path / "meshes" / "widgets"
    src.mkdir(parents=True)
    trimesh.creation.box((0.05, 0.04, 0.03)).export(src / "block.stl")
    trimesh.creation.icosphere(radius=0.03).export(src / "ball.obj")
    (src / "broken.ply").write_text("not a mesh")
    dst = tmp_path / "library"
    assert main(["objects", "import", str(tmp_path / "meshes"), str(dst)]) == 0
    out = capsys.readouterr().out
    assert "imported 2 meshes" in out and "broken.ply" in out
    assert main(["objects", "list", "--library", str(dst)]) == 0
    listing = capsys.readouterr().out
    assert "block" in listing and "ball" in listing
    assert main(["objects", "import", str(tmp_path / "nowhere"), str(dst)]) == 2


def test_demo_leaderboard_scores_oracle_learned_heuristic_and_random(tmp_path, monkeypatch,
                                                                     capsys):
    import argparse

    import simmees.eval.baselines as baselines
    import simmees.eval.evaluate as evaluate
    import simmees.eval.leaderboard as leaderboard
    import simmees.learning.predict as predict
    from simmees.cli.generate import _demo_leaderboard
    from simmees.learning.pretrained import pretrained_checkpoints

    ckpts = pretrained_checkpoints()
    assert [p.stem for p in ckpts] == ["fetch", "robotiq_2f140", "suction_15mm", "suction_25mm"]
    assert sum(p.stat().st_size for p in ckpts) <= 5 * 2**20  # the bound on shipping

    written, scored, predicted = [], [], []

    def fake_predict(checkpoints, data, out, split, **kw):
        predicted.append((split, [p.stem for p in checkpoints]))
        out.mkdir(parents=True, exist_ok=True)
        sel = {"train": {"0/0": "fetch"}, "val": {}, "test": {"3/0": "suction_15mm"}}[split]
        (out / "selection.json").write_text(json.dumps(sel))  # each call overwrites it
        return {"selection": sel}

    monkeypatch.setattr(baselines, "write_baseline",
                        lambda name, *a, split, **k: written.append((name, split)))
    monkeypatch.setattr(predict, "predict", fake_predict)
    monkeypatch.setattr(evaluate, "evaluate", lambda *a, method, split, selection=None, **k:
                        scored.append((method, split, selection)) or {"method": method})
    monkeypatch.setattr(leaderboard, "render", lambda res, fmt: "|".join(r["method"] for r in res))
    args = argparse.Namespace(out=str(tmp_path), workers=1, quiet=True)
    assert _demo_leaderboard(args) == 0
    assert written == [("oracle", "all"), ("heuristic", "all"), ("random", "all")]
    # the demo scores every frame: the checkpoints were trained on another dataset
    names = [p.stem for p in ckpts]
    assert predicted == [("train", names), ("val", names), ("test", names)]
    both = {"0/0": "fetch", "3/0": "suction_15mm"}  # the union of the splits' choices
    assert scored == [("oracle", "all", None), ("learned", "all", both),
                      ("heuristic", "all", None), ("random", "all", None)]
    assert json.loads((tmp_path / "baselines" / "learned" / "selection.json").read_text()) == both
    assert capsys.readouterr().out.strip() == "oracle|learned|heuristic|random"
