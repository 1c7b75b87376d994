"""The paper scripts (benchmarks/paper_*.py) and the findings table they feed.

Every script parses its options; those that can rewrite their report from the JSON they wrote
(``--replot``) do so from the committed results, which exercises the findings logic on real
runs; benchmarks/findings.py collects the rows. The scripts' ``--quick`` runs take 1-6 minutes
each, most of it compiling, so they are marked ``slow`` and run with ``python -m pytest -m slow
tests/test_paper_scripts.py`` (about 20 minutes on 2 cores), not in the default suite.
"""

import importlib
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).parents[1] / "benchmarks"
RESULTS = BENCH / "results"
SCRIPTS = sorted(p.stem for p in BENCH.glob("paper_*.py"))
# Scripts that rewrite their Markdown and findings from their JSON, and the JSON they read.
REPLOT = {"paper_simulation": "paper_simulation.json", "paper_classic_ekf": "paper_classic_ekf.json",
          "paper_cart_lab": "paper_cart_lab.json", "paper_apd_bias": "paper_apd_bias.json",
          "paper_ins_particles": "paper_ins_particles.json", "paper_particles": "paper_particles.json",
          "paper_ukf_alpha": "paper_ukf_alpha.json", "paper_cart_nn": "paper_cart_nn.json"}


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH))
    yield lambda name: importlib.import_module(name)
    sys.path.remove(str(BENCH))


def test_every_paper_script_is_covered():
    assert set(REPLOT) <= set(SCRIPTS)
    assert {"paper_calibration", "paper_field", "paper_particles", "paper_static"} <= set(SCRIPTS)


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_parses_its_options(name, bench, capsys):
    with pytest.raises(SystemExit) as e:
        bench(name).main(["--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "--out" in text and "--quick" in text


@pytest.mark.parametrize("name", sorted(REPLOT))
def test_replot_rewrites_the_findings_from_the_results(name, bench, tmp_path):
    source = RESULTS / name / REPLOT[name]
    if not source.exists():
        pytest.skip(f"no committed results of {name} yet")
    shutil.copy(source, tmp_path / REPLOT[name])
    claims = set(bench("findings").CLAIMS)
    bench(name).main(["--replot", "--out", str(tmp_path)])
    data = json.loads((tmp_path / REPLOT[name]).read_text())
    rows = data["findings"]
    assert rows, "no findings row"
    for row in rows:
        assert row["claim"] in claims, row["claim"]
        assert row["verdict"] and row["measured"] and row["experiment"]
    assert (tmp_path / REPLOT[name].replace(".json", ".md")).read_text().count("|") > 10


def test_findings_table_has_every_claim_and_the_costs(bench, tmp_path, monkeypatch):
    findings = bench("findings")
    shutil.copytree(RESULTS, tmp_path / "results", ignore=shutil.ignore_patterns("*.png"))
    monkeypatch.setattr(findings, "RESULTS", tmp_path / "results")
    findings.main()
    text = (tmp_path / "results" / "FINDINGS.md").read_text()
    for claim in findings.CLAIMS:
        assert f"| {claim} |" in text
    assert "| all of the above |" in text


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(set(SCRIPTS) - {"paper_field", "paper_calibration"}))  # those two: their own files
def test_quick_mode_runs_and_writes_its_results(name, tmp_path):
    p = subprocess.run([sys.executable, str(BENCH / f"{name}.py"), "--quick", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads((tmp_path / "wall.json").read_text())["quick"]
    assert any(tmp_path.glob("*.md"))


def test_verdict_rule_on_its_own_cases(bench):
    v = bench("_verdict")
    assert v.state(v.part("a", 12.0, 3.0, 5.0)) == "holds"        # past the size and 2 s.e.
    assert v.state(v.part("a", 12.0, 7.0, 5.0)) == "absent"       # past the size, not 2 s.e.
    assert v.state(v.part("a", 4.0, 0.5, 5.0)) == "absent"        # past 2 s.e., not the size
    assert v.state(v.part("a", -12.0, 3.0, 5.0)) == "reversed"
    assert v.state(v.part("a", 3.0, 2.0, 10.0, "closeness")) == "holds"    # ±2 s.e. inside ±10
    assert v.state(v.part("a", 3.0, 4.0, 10.0, "closeness")) == "absent"   # 3 + 8 > 10
    held, missed = v.part("x", 12.0, 3.0, 5.0), v.part("y", -12.0, 3.0, 5.0)
    assert v.verdict([held, v.not_judged("z")]) == "reproduced"
    assert v.verdict([missed]) == "not reproduced"
    assert v.verdict([held, missed]) == "partly reproduced: holds: x. Does not: y (reversed)"
    with pytest.raises(ValueError, match="kind"):
        v.part("a", 1.0, 1.0, 1.0, "bigger")


def test_findings_take_the_verdict_from_the_parts_not_the_typed_one(bench, tmp_path, monkeypatch):
    findings, v = bench("findings"), bench("_verdict")
    claim = next(iter(findings.CLAIMS))
    row = {"claim": claim, "measured": "m", "experiment": "e", "verdict": "reproduced",  # typed, and wrong
           "parts": [v.part("the effect", 1.0, 2.0, 5.0)]}
    (tmp_path / "results" / "x").mkdir(parents=True)
    (tmp_path / "results" / "x" / "x.json").write_text(json.dumps({"findings": [row]}))
    monkeypatch.setattr(findings, "RESULTS", tmp_path / "results")
    findings.main()
    text = (tmp_path / "results" / "FINDINGS.md").read_text()
    line = next(t for t in text.splitlines() if t.startswith(f"| {claim} | m |"))
    assert "| not reproduced (0 of 1 parts hold" in line
    assert "- the effect: +1.00 ± 2.00 (needs > 5): absent" in text


def test_field_report_says_replotted_only_when_its_sources_are_older_than_the_run(bench, tmp_path):
    """paper_field's summary is measured when its oldest source file was; a run that wrote every
    source itself is no replot, a report rebuilt from older files says it was replotted."""
    field = bench("paper_field")
    results = {p.stem: json.loads(p.read_text()) for p in sorted((RESULTS / "paper_field").glob("test*.json"))}
    untagged = {k for k, r in results.items() if r["length"] is None and k == f"test{r['test']}"}
    assert untagged
    field.write_report(results, tmp_path)
    old = (tmp_path / "paper_field.md").read_text()
    oldest = min(results[k]["machine"]["date"] for k in untagged if "machine" in results[k])
    assert f"Measured {oldest}" in old and "Replotted" in old
    field.write_report(results, tmp_path, fresh=frozenset(untagged))
    assert "Replotted" not in (tmp_path / "paper_field.md").read_text()
