"""`simmees ablation` on a tiny run; variant labels, findings and the doc splice on toy input;
the Fig. 6 corner cases with both seal models."""

import json

import numpy as np
import pytest
from tiny_config import tiny_toml

from simmees import stages
from simmees.cli import main
from simmees.config import load_config
from simmees.datasets.format import read_scene, scene_filename
from simmees.datasets.stats import DatasetStats, StageRow
from simmees.studies.ablation import (
    PAPER_TABLE_II,
    ablation_config,
    check_findings,
    splice_doc,
    target_contacts,
    trial_outcomes,
    variant_labels,
)
from simmees.studies.corner_cases import CASES, evaluate_cases, render_cases, verdict_table

TINY = tiny_toml(max_objects=2, frames=1, grasp_points=2, suction_points=6, rotations=2)


def test_variant_labels_swap_one_stage():
    st = {"approach": np.array([1, 1, 1, 0]), "seal": np.array([1, 0, 1, 1]),
          "seal_dexnet": np.array([1, 1, 0, 1]), "dynamics": np.array([1, 1, 1, -1]),
          "dynamics_single": np.array([0, -1, 1, -1])}
    lab = variant_labels("suction", st)
    assert lab["method"].tolist() == [True, False, True, False]
    assert lab["DexNetModel"].tolist() == [True, True, False, False]
    assert lab["SingleObjectDynamics"].tolist() == [False, False, True, False]


def test_findings_compare_the_right_columns():
    rows = [StageRow("Sim-Suction-DexNetModel", "suction_15mm", 10, 5, 4, 4, 2),
            StageRow("Sim-Suction-SingleObjectDynamics", "suction_15mm", 10, 5, 2, 2, 2),
            StageRow("Sim-Suction", "suction_15mm", 10, 5, 2, 2, 1),
            StageRow("Sim-Grasp-Simplified-Gripper", "fetch", 10, 3, None, 3, 1),
            StageRow("Sim-Grasp-SingleObjectDynamics", "fetch", 10, 3, None, 3, 1),
            StageRow("Sim-Grasp", "fetch", 10, 3, None, 3, 2)]
    f = check_findings(DatasetStats(rows=rows))
    assert [x["holds"] for x in f] == [True, True, False, False]
    assert f[0]["variant"] == pytest.approx(0.8) and f[0]["method"] == pytest.approx(0.4)


def test_splice_keeps_hand_written_text(tmp_path):
    doc = tmp_path / "r.md"
    splice_doc(doc, "first\n")
    text = doc.read_text()
    doc.write_text("# Title\n" + text + "\nwhy it differs\n")
    splice_doc(doc, "second\n")
    new = doc.read_text()
    assert new.startswith("# Title\n") and "why it differs" in new
    assert "second" in new and "first" not in new


@pytest.mark.slow
def test_ablation_command_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "study"
    doc = tmp_path / "reproduction.md"
    assert main(["-q", "ablation", "--out", str(out), "--scenes", "2", "--config", str(cfg),
                 "--sample", "2", "--workers", "1", "--doc", str(doc),
                 "--authors-standoffs"]) == 0
    text = capsys.readouterr().out
    assert "Table II" in text and "Sim-Grasp-Simplified-Gripper" in text
    # the authors' Fetch standoffs: fingertips 1-7 cm past the point, named in the report
    assert "--authors-standoffs" in text and "Fetch standoffs 1–7 cm" in text
    rep = json.loads((out / "ablation.json").read_text())
    assert [r["method"] for r in rep["rows"]] == list(PAPER_TABLE_II)
    assert rep["rows"][2]["paper"][:3] == [58.05, 14.11, 88.73]  # quoted, not measured
    assert len(rep["findings"]) == 4 and rep["scenes"] == 2
    for vcs in rep["checks"].values():
        for vc in vcs:
            assert vc["sampled"] <= 2 and vc["sampled"] <= vc["disagreeing"]
            assert vc["variant_wrong"] == vc["variant_false_pos"] + vc["variant_false_neg"]
    assert doc.read_text().count("### Table II") == 1
    assert rep["config"]["end_effectors"] == ["fetch", "suction_15mm"]
    assert rep["config"]["ablations"] is True
    assert rep["config"]["candidates"]["grasp_standoff_range"] == pytest.approx([1 / 6, 7 / 6])
    depths = np.concatenate([read_scene(p, frames=False).end_effectors["fetch"]
                             .candidates["depths"] for p in sorted((out / "data" / "scenes")
                                                                   .glob("*.h5"))])
    assert depths.min() >= 0.01 - 1e-12 and depths.max() <= 0.07 + 1e-12


def test_default_config_is_the_papers_pair(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(TINY)
    cfg = ablation_config(load_config(path), scenes=3)
    assert cfg.end_effectors == ["fetch", "suction_15mm"] and cfg.ablations
    assert cfg.num_scenes == 3 and ablation_config().scene.max_objects == 20


CHEAP = [c for c in CASES if c.key in ("rough", "side_by_side", "overlapped")]


def test_corner_cases_spider_rejects_dexnet_accepts(tmp_path):
    results = evaluate_cases(CHEAP)
    for r in results:
        assert not r.web.ok[0], r.case.key
        assert r.dexnet.ok[0], r.case.key
    table = verdict_table(results)
    assert table.count("no seal") == len(CHEAP)
    paths = render_cases(results[:1], tmp_path, size=40)
    assert all(p.exists() and p.stat().st_size > 1000 for p in paths)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One generated study scene (ablations on, 4 objects) with jaw_mass_scale = 3."""
    from simmees.generation.run.driver import generate

    tmp = tmp_path_factory.mktemp("tiny_run")
    path = tmp / "c.toml"
    path.write_text(tiny_toml(max_objects=4, frames=1))
    cfg = ablation_config(load_config(path), scenes=1)
    cfg.seed = 3
    cfg.dynamics.jaw_mass_scale = 3.0
    generate(cfg, tmp / "d", workers=1, progress=False)
    return tmp / "d"


def _ran(er, both: bool = False):
    ran = stages.passed(er.stages, stages.analytic_stages(er.kind)) & (er.stages["dynamics"] >= 0)
    return ran & (er.stages["dynamics_single"] >= 0) if both else ran


@pytest.mark.slow
def test_trial_outcomes_report_the_jaw_trials_masses(tiny_run):
    """The per-bin breakdown bins a parallel-jaw trial by the mass it was simulated with (the
    scene's mass times ``dynamics.jaw_mass_scale``, e.g. the faithful study's 6x), a suction
    trial by the scene's mass."""
    rec = read_scene(tiny_run / "scenes" / scene_filename(0), frames=False)
    masses = dict(zip(np.asarray(rec.instances["instance_id"]).tolist(),
                      np.asarray(rec.instances["mass"], float).tolist(), strict=True))
    seen = 0
    for ee, scale in (("fetch", 3.0), ("suction_15mm", 1.0)):
        er = rec.end_effectors[ee]
        m, _, _ = trial_outcomes(tiny_run, ee, "Sim-Grasp" if ee == "fetch" else "Sim-Suction")
        ids = np.asarray(er.candidates["instance_ids"])[_ran(er)]
        np.testing.assert_allclose(m, [masses[int(i)] * scale for i in ids])
        seen += len(ids)
    assert seen > 0


@pytest.mark.slow
def test_target_contacts_count_every_trial_once(tiny_run):
    """Every trial where both modes ran is counted once, alone or touching, with its clutter
    and single-object verdicts; a target touching nothing but the ground is "alone"."""
    rec = read_scene(tiny_run / "scenes" / scene_filename(0), frames=False)
    for ee in ("fetch", "suction_15mm"):
        er = rec.end_effectors[ee]
        ran = _ran(er, both=True)
        got = target_contacts(tiny_run, ee)
        assert sum(r["trials"] for r in got.values()) == int(ran.sum())
        for mode, stage in (("clutter", "dynamics"), ("single", "dynamics_single")):
            assert sum(r[mode] for r in got.values()) == int((er.stages[stage][ran] == 1).sum())
