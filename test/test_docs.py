"""The docs against the files: the README's size, every relative link, every quoted figure.

Figures quoted in the docs are checked here or generated, so they cannot go stale: each
study figure that README.md, docs/CLI.md or docs/results/ROBUSTNESS.md quotes is parsed
from the doc and compared with the JSON (or Markdown) the study wrote beside it in
docs/results/ (docs/results/ROBUSTNESS.md names the command that writes each file). A
printed figure is held to its file within half a unit of its last printed digit: the doc
rounds, the file does not. Pure file reads, no simulation.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from conftest import REPO_ROOT, pooled_worst

README = REPO_ROOT / "README.md"
DOCS_DIR = REPO_ROOT / "docs"
RESULTS = DOCS_DIR / "results"
DOCS = [README, *sorted(DOCS_DIR.rglob("*.md"))]

#: "A README a newcomer reads in five minutes": at most 12 KiB.
README_MAX_BYTES = 12 * 1024


def test_readme_is_short() -> None:
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes; move detail into docs/"


# ------------------------------------------------------------------ links

_FENCE = re.compile(r"^```.*?^```", re.S | re.M)
_CODE_SPAN = re.compile(r"`[^`]*`")
_COMMENT = re.compile(r"<!--.*?-->", re.S)
_MD_LINK = re.compile(r"\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML_LINK = re.compile(r"""(?:src|href)\s*=\s*["']([^"']+)["']""")
_EXTERNAL = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)  # https:, mailto:, ...


def link_targets(text: str) -> list[str]:
    """The link and image targets of Markdown text, code blocks and code spans left out."""
    prose = _CODE_SPAN.sub("", _FENCE.sub("", _COMMENT.sub("", text)))
    return _MD_LINK.findall(prose) + _HTML_LINK.findall(prose)


def broken_links(doc: Path, text: str) -> list[str]:
    """Each target of ``text`` (read from ``doc``) that is absolute or names no file."""
    bad = []
    for target in link_targets(text):
        if _EXTERNAL.match(target) or target.startswith("#"):
            continue
        path = target.split("#", 1)[0]
        if path.startswith("/"):
            bad.append(f"{target} (absolute: links must be relative)")
        elif not (doc.parent / path).exists():
            bad.append(f"{target} (no such file)")
    return bad


def test_link_check_finds_a_broken_and_an_absolute_link(tmp_path: Path) -> None:
    (tmp_path / "here.md").write_text("x")
    doc = tmp_path / "doc.md"
    text = (
        "[ok](here.md) [ok](here.md#part) [web](https://example.org) [anchor](#top)\n"
        '![missing](img/none.png) [abs](/etc/hosts) <img src="gone.png">\n'
        "`[not a link](nowhere.md)`\n```\n[nor this](nowhere.md)\n```\n"
    )
    assert broken_links(doc, text) == [
        "img/none.png (no such file)",
        "/etc/hosts (absolute: links must be relative)",
        "gone.png (no such file)",
    ]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(REPO_ROOT)))
def test_relative_links_resolve(doc: Path) -> None:
    assert broken_links(doc, doc.read_text(encoding="utf-8")) == []


# ------------------------------------------------------------------ figures


def load(name: str) -> Any:
    return json.loads((RESULTS / name).read_text(encoding="utf-8"))


def doc_text(path: Path) -> str:
    # one line per paragraph, so a quoted phrase may wrap in the file
    return re.sub(r"\s*\n\s*", " ", path.read_text(encoding="utf-8"))


def quoted(text: str, pattern: str) -> re.Match[str]:
    """The one place ``text`` quotes ``pattern``; a doc that drops or doubles it fails."""
    found = list(re.finditer(pattern, text))
    assert len(found) == 1, f"expected the doc to quote {pattern!r} once, found {len(found)}"
    return found[0]


def agrees(printed: str, value: float, scale: float = 1.0) -> bool:
    """``printed`` (a number as the doc prints it) is ``value * scale`` rounded."""
    number = printed.replace("−", "-").replace(",", "")
    decimals = len(number.split(".")[1]) if "." in number else 0
    return abs(float(number) - value * scale) <= 0.5 * 10.0**-decimals + 1e-9


def check(printed: str, value: float, scale: float = 1.0) -> None:
    assert agrees(printed, value, scale), f"the doc says {printed}, the file {value * scale}"


def test_agrees_is_half_a_printed_unit() -> None:
    assert agrees("44.7", 0.447, 100) and agrees("44.7", 0.44749, 100)
    assert not agrees("44.7", 0.4476, 100) and not agrees("973", 974)
    assert agrees("−150.44", -150.44201303765615) and not agrees("−150.44", 150.44)


def table(text: str, first_header: str) -> dict[str, list[str]]:
    """The Markdown table whose first header cell starts with ``first_header``, by row key."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0].startswith(first_header):
            rows = {}
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                cells = [c.strip() for c in row.strip().strip("|").split("|")]
                rows[cells[0]] = cells[1:]
            return rows
    raise AssertionError(f"no table headed {first_header!r}")


NUM = r"(−?-?\d+(?:\.\d+)?)"


def numbers(cell: str) -> list[str]:
    return re.findall(r"−?\d+(?:\.\d+)?", cell.replace("**", ""))


def levels(result: dict) -> dict[float, dict]:
    """A robustness.json's levels by mismatch, its main level included."""
    main = {"successes": result["successes"], "ci95_wilson": result["ci95_wilson"]}
    return {result["mismatch"]: main, **{lv["mismatch"]: lv for lv in result["levels"]}}


def rate(level: dict, runs: int = 1000) -> float:
    return level["successes"] / runs


# README.md


def test_readme_figures() -> None:
    text = doc_text(README)
    sim, lim = load("simulate.json"), load("limits.json")["designs"]
    m = quoted(
        text, rf"turns the wheels {NUM}° \({NUM} m\) and peaks at {NUM} A \(arm\) and {NUM} A"
    )
    check(m[1], sim["max_wheel_angle_deg"])
    check(m[2], sim["max_travel_m"])
    check(m[3], sim["peak_arm_current_a"])
    check(m[4], sim["peak_wheel_current_a"])
    baseline = table((RESULTS / "compare.md").read_text(), "controller")[
        "velocity-blind two-level baseline"
    ]
    assert quoted(text, rf"turns them {NUM}°")[1] == baseline[0]
    m = quoted(text, rf"gets up in {NUM} % of {NUM} runs")
    paper = load("robustness.json")
    check(m[1], paper["success_rate"], 100)
    assert int(m[2]) == paper["runs"]
    robust = load("robust/robustness.json")
    check(quoted(text, rf"tuned with `wheelarm tune`\) in {NUM} %")[1], robust["success_rate"], 100)
    m = quoted(text, rf"from every start: {NUM} and {NUM} of {NUM}")
    assert (int(m[1]), int(m[2])) == (
        lim["controller"]["upright"],
        lim["controller_robust"]["upright"],
    )
    assert int(m[3]) == lim["controller"]["starts"]
    arm_first = load("arm_first/limits.json")["designs"]["controller_robust_af"]
    m = quoted(text, rf"first, the robust design gets up from {NUM}")
    assert int(m[1]) == arm_first["upright"]
    # the randomised study on MuJoCo, both designs, and the robust design's worst corner
    mj_robust, mj_paper = load("mujoco/mj_robustness.json"), load("mujoco/paper/mj_robustness.json")
    m = quoted(
        text, rf"robust design stands up in {NUM} % of {NUM} runs and the paper's in {NUM} %"
    )
    check(m[1], mj_robust["success_rate"], 100)
    assert int(m[2]) == mj_robust["runs"] == mj_paper["runs"]
    check(m[3], mj_paper["success_rate"], 100)
    assert (
        quoted(text, rf"\(seed {NUM}, never")[1] == str(mj_robust["seed"]) == str(mj_paper["seed"])
    )
    assert (mj_robust["physics"], mj_robust["mismatch"]) == ("mujoco", 0.1)
    worst = load("worstcase/worstcase.json")["worst_fresh_noise"]
    check(quoted(text, rf"stands up in {NUM} % of its runs")[1], worst["success"], 100)
    # the design shipped as robust since issue 24, and its four goals
    held_out = [load(f"alternatives/robust_corner_lf_seed{n}.json") for n in (31, 41, 81)]
    m = quoted(text, rf"goals: {NUM}–{NUM} % at ±10 % on three held-out seeds, {NUM} of {NUM} runs")
    check(m[1], min(r["success_rate"] for r in held_out), 100)
    check(m[2], max(r["success_rate"] for r in held_out), 100)
    pooled = [
        pooled_worst(load(f"alternatives/worstcase_robust_corner_lf{n}.json"))
        for n in ("", "_seed43", "_seed83")
    ]
    assert (int(m[3]), int(m[4])) == min(pooled)
    shipped_af = load("arm_first/limits_robust_corner_lf_af.json")["designs"]
    lim_af = shipped_af["controller_robust_corner_lf_af"]
    m = quoted(text, rf"{NUM} of the {NUM} starts under the limits; on\s+MuJoCo {NUM} %")
    assert (int(m[1]), int(m[2])) == (lim_af["upright"], lim_af["starts"])
    mj_lf = load("mujoco/corner_lf/mj_robustness.json")
    check(m[3], mj_lf["success_rate"], 100)
    assert (mj_lf["runs"], mj_lf["seed"], mj_lf["design"]) == (
        400,
        22,
        "config/controller_robust_corner_lf.yaml",
    )
    # the alternative beside which the robust design ships (docs/results/ALTERNATIVES.md)
    sta = load("alternatives/sta_seed31.json")
    check(quoted(text, rf"a super-twisting SMC gets {NUM} %")[1], sta["success_rate"], 100)
    assert (sta["runs"], sta["mismatch"]) == (1000, 0.1)
    m = quoted(text, r"box \(n1 = Kt1 = 0.9, m1 = l1 = J1 = n2 = 1.1\)")
    assert worst["factors"] == {
        "n1": 0.9,
        "Kt1": 0.9,
        "m1": 1.1,
        "l1": 1.1,
        "J1": 1.1,
        "n2": 1.1,
    }, m


# docs/CLI.md


def test_cli_figures() -> None:
    text = doc_text(DOCS_DIR / "CLI.md")
    st, sim, sweep = load("stability.json"), load("simulate.json"), load("sweep.json")
    check(quoted(text, rf"Proposition 1 margin {NUM} kg m²")[1], st["proposition1_margin"])
    assert all(m > 0 for m in st["assumption1"].values())
    assert quoted(text, r"all (\w+) inequalities")[1] == "eight" and len(st["assumption1"]) == 8
    check(quoted(text, rf"that of \(25\) is {NUM}\)")[1], st["assumption1"]["eq25"])
    check(quoted(text, rf"γ = {NUM};")[1], st["gamma"])
    m = quoted(text, rf"boundary of E at q3\(0\) = {NUM}° \(as the paper reports\) and at {NUM}°")
    check(m[1], max(st["boundary_q3_deg"]))
    check(m[2], min(st["boundary_q3_deg"]))
    m = quoted(text, rf"switch to LQR at {NUM} s, largest wheel angle {NUM}° \({NUM} m;")
    check(m[1], sim["switch_time_s"])
    check(m[2], sim["max_wheel_angle_deg"])
    check(m[3], sim["max_travel_m"])
    m = quoted(
        text, rf"peak currents {NUM} A \(arm\) and {NUM} A \(wheel\), final \|q1\|, \|q3\| < {NUM}°"
    )
    check(m[1], sim["peak_arm_current_a"])
    check(m[2], sim["peak_wheel_current_a"])
    assert max(abs(sim["final_q1_deg"]), abs(sim["final_q3_deg"])) < float(m[3])
    m = quoted(text, rf"{NUM} runs, {NUM} start in E, all {NUM} enter it, none leaves")
    assert [int(g) for g in m.groups()] == [sweep["runs"], sweep["start_in_e"], sweep["entered_e"]]
    assert sweep["entered_e"] == sweep["runs"] and sweep["left_e_after_entry"] == 0
    paper = load("limits.json")["designs"]["controller"]
    m = quoted(text, rf"starts above about {NUM}° saturate the wheel motors and above about {NUM}°")
    check(m[1], paper["clipped_ranges_deg"][0][0])
    assert most_fall_above(float(m[2].replace("−", "-")), "controller")


def most_fall_above(q3_deg: float, design: str) -> bool:
    """More than half of the limits sweep's starts above ``q3_deg`` fall (or fault)."""
    lim = load("limits.json")
    outcome = lim["per_start"][design]["outcome"]
    above = [o for q, o in zip(lim["q3_0_deg"], outcome, strict=True) if q > q3_deg]
    return sum(o in ("fell", "fault") for o in above) > len(above) / 2


# docs/results/ROBUSTNESS.md

ROBUSTNESS = RESULTS / "ROBUSTNESS.md"


def test_robustness_quotes_the_compare_table() -> None:
    text = ROBUSTNESS.read_text(encoding="utf-8")
    compare = (RESULTS / "compare.md").read_text(encoding="utf-8")
    for line in compare.splitlines():
        assert line in text.splitlines(), f"ROBUSTNESS.md lacks the compare.md row {line!r}"
    rows = table(compare, "controller")
    smc, base = rows["SMC + LQR (paper's method)"], rows["velocity-blind two-level baseline"]
    flat = doc_text(ROBUSTNESS)
    ratio = float(base[0]) / float(smc[0])
    assert int(quoted(flat, r"It travels (\d+)× farther")[1]) == round(ratio)
    m = quoted(flat, rf"needs the current limits for {NUM} ticks \({NUM} s\)")
    assert m[1] == base[4]
    check(m[2], int(base[4]) * 0.01)  # 100 Hz


def test_robustness_monte_carlo_table() -> None:
    text = ROBUSTNESS.read_text(encoding="utf-8")
    paper = load("robustness.json")
    rows = table(text, "mismatch ±m")
    by_level = levels(paper)
    keys = {"0 (noise only)": 0.0, "2 %": 0.02, "5 %": 0.05, "**10 %**": 0.1, "20 %": 0.2}
    assert set(rows) == set(keys)
    for key, m in keys.items():
        n, successes, pct, ci = rows[key][:4]
        lv = by_level[m]
        assert int(n.strip("*")) == paper["runs"]
        assert int(successes.strip("*")) == lv["successes"]
        check(numbers(pct)[0], rate(lv), 100)
        lo, hi = numbers(ci)[:2]
        check(lo, lv["ci95_wilson"][0], 100)
        check(hi, lv["ci95_wilson"][1], 100)
    cp = numbers(rows["**10 %**"][3])[2:4]
    check(cp[0], paper["ci95_clopper_pearson"][0], 100)
    check(cp[1], paper["ci95_clopper_pearson"][1], 100)


def test_robustness_failures_and_sensitivity() -> None:
    flat = doc_text(ROBUSTNESS)
    paper = load("robustness.json")
    out = paper["outcomes"]
    m = quoted(
        flat, rf"failures are {NUM} falls .*?, {NUM} still moving, {NUM} not upright, {NUM} over"
    )
    kinds = ("fell", "moving", "not_upright", "overcurrent")
    assert [int(g) for g in m.groups()] == [out[k] for k in kinds]
    sens = {s["param"]: s for s in paper["sensitivity"]}

    def span(names: tuple[str, str], side: str) -> tuple[int, int]:
        vals = [round(100 * sens[n][f"fail_rate_{side}"]) for n in names]
        return min(vals), max(vals)

    m = quoted(flat, r"failure rate is (\d+)–(\d+) %, against (\d+)–(\d+) % above nominal")
    assert (int(m[1]), int(m[2])) == span(("n1", "Kt1"), "low")
    assert (int(m[3]), int(m[4])) == span(("n1", "Kt1"), "high")
    m = quoted(flat, r"comes next \((\d+)–(\d+) % against (\d+)–(\d+) %\)")
    assert (int(m[1]), int(m[2])) == span(("m1", "l1"), "high")
    assert (int(m[3]), int(m[4])) == span(("m1", "l1"), "low")


def test_robustness_robust_design_table() -> None:
    text = ROBUSTNESS.read_text(encoding="utf-8")
    rows = table(text, "`wheelarm robustness --n 1000 --seed 0`")
    paper, robust = levels(load("robustness.json")), levels(load("robust/robustness.json"))
    seed1 = levels(load("robust/seed1/robustness.json"))
    seed2 = levels(load("robust/seed2/robustness.json"))
    p, r = rows["no mismatch"]
    check(numbers(p)[0], rate(paper[0.0]), 100)
    check(numbers(r)[0], rate(robust[0.0]), 100)
    p, r = rows["±2 % / ±5 %"]
    for cell, design in ((p, paper), (r, robust)):
        a, b = numbers(cell)
        check(a, rate(design[0.02]), 100)
        check(b, rate(design[0.05]), 100)
    rows_seeds = (
        ("**±10 %** (95 % CI)", 0.1, (seed1, seed2)),
        ("**±20 %** (95 % CI)", 0.2, (seed1,)),
    )
    for key, m, extra in rows_seeds:
        p, r = rows[key]
        for cell, design in ((p, paper), (r, robust)):
            pct, lo, hi = numbers(cell)[:3]
            check(pct, rate(design[m]), 100)
            check(lo, design[m]["ci95_wilson"][0], 100)
            check(hi, design[m]["ci95_wilson"][1], 100)
        # "seeds 1, 2: 97.8 %, 98.4 %" or "seed 1: 83.2 %": the seed numbers, then their rates
        seeds = numbers(r.split("seed", 1)[1])
        assert seeds[: len(extra)] == [str(i + 1) for i in range(len(extra))]
        for printed, design in zip(seeds[len(extra) :], extra, strict=True):
            check(printed, rate(design[m]), 100)
    p, r = rows["falls at ±10 %"]
    rob = load("robust/robustness.json")["outcomes"]
    assert int(p) == load("robustness.json")["outcomes"]["fell"]
    assert [int(x) for x in numbers(r)] == [rob["fell"], rob["moving"], rob["overcurrent"]]
    p, r = rows["nominal run from −120°: largest wheel angle, peak currents"]
    for cell, sim in ((p, load("simulate.json")), (r, load("robust/simulate.json"))):
        angle, arm, wheel = numbers(cell)
        check(angle, sim["max_wheel_angle_deg"])
        check(arm, sim["peak_arm_current_a"])
        check(wheel, sim["peak_wheel_current_a"])
    lim = load("limits.json")["designs"]
    (cells,) = (v for k, v in rows.items() if k.startswith("the 1801 starts −180…0° under"))
    for cell, name in zip(cells, ("controller", "controller_robust"), strict=True):
        n, share = numbers(cell)
        assert int(n) == lim[name]["upright"]
        check(share, lim[name]["upright_share"], 100)


def test_robustness_tune_figures() -> None:
    flat = doc_text(ROBUSTNESS)
    s1, s2 = load("tune/stage1.json"), load("tune/stage2.json")
    m = quoted(flat, r"took about (\d+) and (\d+) minutes")
    assert (int(m[1]), int(m[2])) == (round(s1["wall_s"] / 60), round(s2["wall_s"] / 60))
    m = quoted(flat, rf"held out they gave {NUM} % and {NUM} % at ±10 %")
    check(m[1], s1["final"]["tuned"]["success_rate"], 100)
    check(m[2], s2["final"]["tuned"]["success_rate"], 100)
    assert s1["settings"]["mismatch"] == s2["settings"]["mismatch"] == 0.1


def test_robustness_region_of_attraction() -> None:
    text = ROBUSTNESS.read_text(encoding="utf-8")
    roa = load("roa.json")
    flat = doc_text(ROBUSTNESS)
    m = quoted(flat, r"(\d+) of the (\d+) starts lie in E")
    assert (int(m[1]), int(m[2])) == (roa["start_in_e"], roa["points"])
    rows = table(text, "variant")
    keys = {
        "SMC alone, no current limit": "smc",
        "SMC + LQR switch, no limit": "smc+switch",
        "SMC + switch + current limits (4 A / 12 A)": "smc+switch+limits",
    }
    assert set(rows) == set(keys)
    for key, variant in keys.items():
        v = roa["variants"][variant]
        up, outside, failed = rows[key]
        assert up == f"{v['success']} / {roa['points']}"
        assert (int(outside), int(failed)) == (v["success_outside_e"], v["fail_in_e"])
    fail = roa["variants"]["smc+switch+limits"]["fail_in_e"]
    assert int(quoted(flat, r"and (\d+) starts inside E fail")[1]) == fail


def test_robustness_under_the_current_limits() -> None:
    text = ROBUSTNESS.read_text(encoding="utf-8")
    flat = doc_text(ROBUSTNESS)
    lim = load("limits.json")
    rows = table(text, "design")
    keys = {"paper": "controller", "robust": "controller_robust"}
    assert {re.match(r"\w+", k)[0] for k in rows} == set(keys)
    for key, cells in rows.items():
        d = lim["designs"][keys[re.match(r"\w+", key)[0]]]
        upright, never, fell, not_moving, lifted = cells
        n, starts, share = numbers(upright)
        assert (int(n), int(starts)) == (d["upright"], d["starts"])
        check(share, d["upright_share"], 100)
        assert int(never) == d["upright_never_clipped"]
        assert int(fell) == d["outcomes"]["fell"]
        assert [int(x) for x in numbers(not_moving)] == [
            d["outcomes"]["not_upright"],
            d["outcomes"]["moving"],
        ]
        n, share = numbers(lifted)
        assert int(n) == d["limits_lifted"]["upright"]
        check(share, d["limits_lifted"]["upright_share"], 100)
    paper, robust = lim["designs"]["controller"], lim["designs"]["controller_robust"]
    m = quoted(flat, rf"design gets up from every start below {NUM}°")
    check(m[1], paper["failure_ranges"][0]["from_deg"])
    m = quoted(flat, rf"falls there in three stretches from {NUM}° to {NUM}°")
    near = [r for r in robust["failure_ranges"] if r["to_deg"] < -150.0]
    assert len(near) == 3
    check(m[1], near[0]["from_deg"])
    check(m[2], near[-1]["to_deg"])
    m = quoted(flat, rf"passes 12 A from q3\(0\) ≈ {NUM}° and grows to about {NUM} A at 0°")
    check(m[1], paper["clipped_ranges_deg"][0][0])
    for d in (paper, robust):  # "about 55 A": each design's unbounded demand, within 5 %
        assert abs(d["limits_lifted"]["peak_wheel_a_max"] / float(m[2]) - 1) < 0.05
    m = quoted(flat, rf"above {NUM}° most fall \(the robust design")
    assert most_fall_above(float(m[1].replace("−", "-")), "controller")
    assert most_fall_above(float(m[1].replace("−", "-")), "controller_robust")
    m = quoted(flat, rf"the robust design: every start above {NUM}°")
    check(m[1], robust["failure_ranges"][-1]["from_deg"])
    assert robust["failure_ranges"][-1]["to_deg"] == 0.0
    m = quoted(
        flat, r"brings up \*\*(\d+) fewer\*\* starts than the paper's \((\d+) against (\d+)\)"
    )
    assert [int(g) for g in m.groups()] == [
        paper["upright"] - robust["upright"],
        robust["upright"],
        paper["upright"],
    ]


# docs/ROBUST_DESIGN.md, "Tuning"


def test_robust_design_measured_table() -> None:
    doc = DOCS_DIR / "ROBUST_DESIGN.md"
    rows = table(doc.read_text(encoding="utf-8"), "mismatch ±m")
    paper = levels(load("robustness.json"))
    files = (
        "robust/robustness.json",
        "robust/seed1/robustness.json",
        "robust/seed2/robustness.json",
    )
    seeds = [levels(load(f)) for f in files]
    keys = {"0": 0.0, "2 %": 0.02, "5 %": 0.05, "**10 %**": 0.1, "**20 %**": 0.2}
    assert set(rows) == set(keys)
    for key, m in keys.items():
        *robust, p = rows[key]
        check(numbers(p)[0], rate(paper[m]), 100)
        for cell, design in zip(robust, seeds, strict=True):
            if not cell:
                continue
            pct, *ci = numbers(cell)
            check(pct, rate(design[m]), 100)
            if ci:  # "98.9 % (98.0–99.4)": the rate, then its Wilson interval
                for printed, value in zip(ci, design[m]["ci95_wilson"], strict=True):
                    check(printed, value, 100)
    sim = load("robust/simulate.json")
    flat = doc_text(doc)
    m = quoted(
        flat,
        rf"largest wheel angle \*\*{NUM}°\*\* \({NUM} m; paper {NUM}°\), "
        rf"peak currents {NUM} / {NUM} A, switch to LQR at {NUM} s",
    )
    values = (
        sim["max_wheel_angle_deg"],
        sim["max_travel_m"],
        load("simulate.json")["max_wheel_angle_deg"],
        sim["peak_arm_current_a"],
        sim["peak_wheel_current_a"],
        sim["switch_time_s"],
    )
    for printed, value in zip(m.groups(), values, strict=True):
        check(printed, value)
