"""The HTML report: self-contained, numbers equal to the CSVs, claims, renders in Chromium."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
import yaml

from pdtorch.report import claims
from pdtorch.stats import find_test

CHROMIUM = next(
    (shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)),
    None,
)


CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


class _Collector(HTMLParser):
    """Every tag's attributes, the numbers of the results and tests tables with their text,
    and the verdict of every claim."""

    def __init__(self):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []
        self.numbers: list[dict] = []
        self.verdicts: dict[int, str] = {}
        self.rep_verdicts: dict[tuple[str, int], str] = {}  # (representation, claim number)
        self.gains: list[dict] = []  # the gain tables' rows: system, vfunction, method, text
        self._gain: dict | None = None
        self._table = self._system = self._method = self._baseline = self._outcome = None
        self._span: dict | None = None
        self._row: dict = {}
        self._claim: int | None = None
        self._verdict: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.attrs.append((tag, a))
        classes = (a.get("class") or "").split()
        if tag == "div" and "claim" in classes and (a.get("id") or "").startswith("claim"):
            self._claim = int(a["id"][5:])
        elif tag == "div" and "claim" in classes and a.get("data-vfunction"):
            self._claim = (a["data-vfunction"], int(a["data-number"]))
        elif tag == "td" and self._table == "gains" and a.get("data-key") == "gain_error":
            self._gain = {"system": self._system, "text": "", **self._row}
        elif tag == "span" and "verdict" in classes and self._claim is not None:
            self._verdict = ""
        elif tag == "table":
            self._system = a.get("data-system")
            self._vfunction = a.get("data-vfunction", "multilinear")
            self._table = (a.get("class") or "").split()[0] if a.get("class") else None
        elif tag == "tr":
            self._method = a.get("data-method")
            self._row = {"vfunction": a.get("data-vfunction"), "method": a.get("data-method")}
            self._outcome = a.get("data-outcome")
            self._baseline = a.get("data-baseline")
        elif tag == "td" and self._table == "results":
            self._baseline = a.get("data-baseline")
        elif tag == "span" and "num" in classes and self._system:
            self._span = {
                **a,
                "table": self._table,
                "system": self._system,
                "vfunction": self._vfunction,
                "method": self._method,
                "baseline": self._baseline,
                "outcome": self._outcome,
                "text": "",
            }

    def handle_data(self, data):
        if self._span is not None:
            self._span["text"] += data
        if self._verdict is not None:
            self._verdict += data
        if self._gain is not None:
            self._gain["text"] += data

    def handle_endtag(self, tag):
        if tag == "span" and self._span is not None:
            self.numbers.append(self._span)
            self._span = None
        elif tag == "span" and self._verdict is not None:
            target = self.rep_verdicts if isinstance(self._claim, tuple) else self.verdicts
            target[self._claim] = self._verdict.strip()
            self._verdict = self._claim = None
        elif tag == "td" and self._gain is not None:
            self.gains.append(self._gain)
            self._gain = None
        elif tag == "table":
            self._system = self._table = None


def parse(html: str) -> _Collector:
    c = _Collector()
    c.feed(html)
    return c


@pytest.mark.slow
def test_the_provenance_lists_the_code_hash_of_every_class_the_run_used(quick_run):
    from pdtorch import config as cfg
    from pdtorch import plan

    html = quick_run.report.read_text()
    conf = cfg.load(quick_run.results / "config.yaml")
    code = cfg.run_code(conf, plan.evaluations(conf))
    section = html[html.index('id="provenance-code"') :]
    for role in code:
        for name, ident in code[role].items():
            assert f"<code>{ident['hash']}</code>" in section, (role, name)
            assert f"<code>{ident['class']}</code>" in section, (role, name)
    assert 'id="provenance-plugins"' in html


def test_report_is_self_contained(quick_run):
    html = quick_run.report.read_text()
    tags = parse(html).attrs
    for tag, attrs in tags:
        for key in ("src", "href", "srcset", "data-src"):
            value = attrs.get(key)
            if value is not None:
                assert value.startswith(("data:", "#")), f"<{tag} {key}={value[:80]!r}> is external"
    assert not re.search(r"@import|url\((?!['\"]?data:)", html), "CSS must not load anything"
    assert "<script" not in html.lower()
    imgs = [a for t, a in tags if t == "img"]
    assert len(imgs) >= 6 and all(a["src"].startswith("data:image/png;base64,") for a in imgs)


def _check_numbers(html: str, quick_run) -> None:
    """Every number of the results and tests tables equals its CSV cell, and is shown to its
    stated digits; every system x method row and every tests.csv row is there."""
    summary = pd.read_csv(quick_run.results / "summary.csv")
    all_tests = pd.read_csv(quick_run.results / "tests.csv")
    # the tests tables show the multilinear families; the representation tables the rest
    tests = all_tests[
        (all_tests["vfunction"] == "multilinear")
        & (all_tests["baseline_vfunction"] == "multilinear")
    ]
    regret_path = quick_run.results / "regret_summary.csv"
    regret = pd.read_csv(regret_path) if regret_path.exists() else None
    numbers = parse(html).numbers
    systems = [s for s, c in quick_run.config["systems"].items() if c.get("evaluation")]
    seen, seen_rep, test_rows = set(), set(), set()
    for n in numbers:
        if n["table"] == "regret":  # the regret table's cells are regret_summary.csv's
            sel = regret[
                (regret["system"] == n["system"])
                & (regret["method"] == n["method"])
                & (regret["vfunction"] == n["vfunction"])
            ]
            expected = float(sel.iloc[0][n["data-col"]]) if len(sel) == 1 else None
        elif n["table"] == "tests":
            sel = tests[
                (tests["system"] == n["system"])
                & (tests["outcome"] == n["outcome"])
                & (tests["method"] == n["method"])
                & (tests["baseline"] == n["baseline"])
            ]
            test_rows.add((n["system"], n["outcome"], n["method"], n["baseline"], n["data-col"]))
            expected = float(sel.iloc[0][n["data-col"]]) if len(sel) == 1 else None
        elif n["data-col"] == "p_holm" and n["baseline"].startswith("vs_multilinear_"):
            sel = all_tests[
                (all_tests["system"] == n["system"])
                & (all_tests["outcome"] == n["baseline"].removeprefix("vs_multilinear_"))
                & (all_tests["method"] == n["method"])
                & (all_tests["baseline"] == n["method"])
                & (all_tests["vfunction"] == n["vfunction"])
                & (all_tests["baseline_vfunction"] == "multilinear")
            ]
            expected = float(sel.iloc[0]["p_holm"]) if len(sel) == 1 else None
        elif n["data-col"] == "p_holm":  # results table: read in its direction (mirrored)
            t = find_test(
                all_tests, n["system"], n["method"], n["baseline"], vfunction=n["vfunction"]
            )
            sel, expected = [t], float(t["p_holm"]) if t else None
        else:
            sel = summary[
                (summary["system"] == n["system"])
                & (summary["method"] == n["method"])
                & (summary["vfunction"] == n["vfunction"])
            ]
            expected = float(sel.iloc[0][n["data-col"]]) if len(sel) == 1 else None
        assert len(sel) == 1 and expected is not None, n
        value = float(n["data-value"])
        assert value == expected or (math.isnan(value) and math.isnan(expected)), n
        shown = float(n["text"].replace("−", "-")) / float(n["data-scale"])
        digits = int(n["data-digits"])
        assert math.isclose(shown, expected, rel_tol=0.51 * 10 ** (1 - digits), abs_tol=1e-300), n
        if n["vfunction"] == "multilinear":
            seen.add((n["system"], n["method"], n["data-col"], n["baseline"]))
        else:
            seen_rep.add((n["system"], n["vfunction"], n["method"], n["data-col"]))
    # every system x method has its row, with every column
    from pdtorch.config import representation_methods

    for s in systems:
        for m in representation_methods(quick_run.config, s, "multilinear"):
            cols = {c for (s2, m2, c, _) in seen if (s2, m2) == (s, m)}
            assert {
                "mean_avg_reward",
                "mean_ci_low",
                "iqm_avg_reward",
                "success_rate",
                "mean_ss_error",
                "mean_chattering",
                "evals_per_decision",
                "ms_per_decision",
            } <= cols
            if m != "discrete":
                assert (s, m, "p_holm", "discrete") in seen
            if m != "fine_grid":
                assert (s, m, "p_holm", "fine_grid") in seen
    # every other representation's summary row is in its table
    for _, r in summary[summary["vfunction"] != "multilinear"].iterrows():
        assert (r["system"], r["vfunction"], r["method"], "mean_avg_reward") in seen_rep
        assert (r["system"], r["vfunction"], r["method"], "p_holm") in seen_rep
    # every multilinear row of tests.csv, with its effect sizes
    for _, t in tests.iterrows():
        for col in ("p_holm", "mean_diff", "mean_diff_ci_low", "hl_shift"):
            assert (t["system"], t["outcome"], t["method"], t["baseline"], col) in test_rows


def _expected_verdicts(quick_run) -> dict[int, str]:
    """The claims recomputed from the run's CSVs and config."""
    from pdtorch import config as cfg

    conf = cfg.load(quick_run.results / "config.yaml")
    result = claims.check_claims(
        pd.read_csv(quick_run.results / "summary.csv"),
        pd.read_csv(quick_run.results / "tests.csv"),
        pd.read_csv(quick_run.results / "episodes.csv"),
        [s for s, c in conf["systems"].items() if c.get("evaluation")],
        margin=conf["stats"]["equivalence_margin"],
        confidence=conf["stats"]["confidence"],
    )
    out = {c.number: c.verdict for c in result}
    from pdtorch.plan import gain_skipped, gain_systems
    from pdtorch.report import local_optimality as lo

    anchored = gain_systems(conf)
    pairs = [(s, r) for s in anchored for r in conf["systems"][s]["representations"]]
    gains = lo.load_gains(quick_run.results, pairs)
    out[lo.NUMBER] = lo.lqr_claim(gains, anchored, gain_skipped(conf)).verdict
    return out


def _expected_representation_verdicts(quick_run) -> dict[tuple[str, int], str]:
    """The claims on every representation other than multilinear, from the CSVs."""
    from pdtorch import config as cfg

    conf = cfg.load(quick_run.results / "config.yaml")
    summary = pd.read_csv(quick_run.results / "summary.csv")
    out = {}
    for rep in dict.fromkeys(summary.loc[summary["vfunction"] != "multilinear", "vfunction"]):
        systems = [
            s
            for s, c in conf["systems"].items()
            if c.get("evaluation") and rep in c["representations"]
        ]
        result = claims.check_claims(
            summary,
            pd.read_csv(quick_run.results / "tests.csv"),
            pd.read_csv(quick_run.results / "episodes.csv"),
            systems,
            margin=conf["stats"]["equivalence_margin"],
            confidence=conf["stats"]["confidence"],
            vfunction=rep,
        )
        out |= {(rep, c.number): c.verdict for c in result}
    return out


@pytest.mark.slow
def test_results_table_numbers_equal_the_csvs(quick_run):
    _check_numbers(quick_run.report.read_text(), quick_run)


@pytest.mark.slow
def test_report_states_every_claim(quick_run):
    html = quick_run.report.read_text()
    parsed = parse(html)
    verdicts = parsed.verdicts
    assert sorted(verdicts) == [1, 2, 3, 4, 5]
    assert verdicts == _expected_verdicts(quick_run)
    # the four-line summary above the methods prose: the paper's claims' verdicts, in order
    summary = re.findall(r'<strong class="summary-verdict">(.*?)</strong>', html)
    assert summary == [verdicts[k] for k in (1, 2, 3, 4)]
    assert html.index('id="verdict-summary"') < html.index('id="methods"')
    assert parsed.rep_verdicts == _expected_representation_verdicts(quick_run)
    assert ("pchip", 1) in parsed.rep_verdicts  # quick.yaml evaluates pchip on the pendulum
    for v in parsed.rep_verdicts.values():
        assert v.startswith(claims.VERDICTS)
    for v in verdicts.values():
        assert v.startswith(claims.VERDICTS)
    conf = yaml.safe_load((quick_run.results / "config.yaml").read_text())
    margin = conf["stats"]["equivalence_margin"]
    assert f"δ = {margin:g} × |fine_grid's" in html  # the margin is printed
    assert "exactly" in html and "Hodges–Lehmann" in html  # the methods text
    assert "Provenance" in html and "snakemake" in html and "torch" in html


_PROBE = (
    "<script>window.__errors=[];"
    "window.addEventListener('error',e=>__errors.push(String(e.message||e.target&&e.target.src||e)),true);"
    "const _ce=console.error;console.error=(...a)=>{__errors.push(a.join(' '));_ce(...a)};"
    "window.addEventListener('load',()=>{const imgs=[...document.images];"
    # a figure is blank when its grey levels (drawn at a 200 px width) have almost no spread:
    # a standard deviation below 5 of 255 (the report's figures: 17 to 96; a white image: 0)
    "const blank=imgs.filter(i=>{const c=document.createElement('canvas');"
    "c.width=200;c.height=Math.max(1,Math.round(200*i.naturalHeight/Math.max(1,i.naturalWidth)));"
    "const g=c.getContext('2d');g.drawImage(i,0,0,c.width,c.height);"
    "const d=g.getImageData(0,0,c.width,c.height).data;let s=0,s2=0,n=0;"
    "for(let k=0;k<d.length;k+=4){const v=(d[k]+d[k+1]+d[k+2])/3;s+=v;s2+=v*v;n++;}"
    "return Math.sqrt(Math.max(0,s2/n-(s/n)**2))<5;}).map(i=>i.alt);"
    "const shown=imgs.filter(i=>{const r=i.getBoundingClientRect();"
    "return r.width>50&&r.height>50;}).length;"
    # a table overflows its card (the claim card, else the main column) when its right edge
    # passes the card's content box: a table inside a scroll box counts too (it is cut off)
    "const over=[...document.querySelectorAll('table')].map(t=>{"
    "const card=t.closest('.claim')||t.closest('main');const cs=getComputedStyle(card);"
    "const right=card.getBoundingClientRect().right-parseFloat(cs.paddingRight)"
    "-parseFloat(cs.borderRightWidth);const r=t.getBoundingClientRect();"
    "return r.width>0&&r.right>right+0.5?(card.id||card.tagName)+':'+Math.round(r.right-right)"
    "+'px':null;}).filter(x=>x);"
    "const r={errors:__errors,images:imgs.length,shown:shown,blank:blank,overflow:over,"
    "broken:imgs.filter(i=>!(i.complete&&i.naturalWidth>0)).map(i=>i.alt)};"
    "const p=document.createElement('pre');p.id='__probe';p.textContent=JSON.stringify(r);"
    "document.body.appendChild(p);});</script>"
)


@pytest.mark.slow
def test_report_renders_in_headless_chromium(quick_run, tmp_path):
    """Open the report (file://) in headless Chromium: no console errors, every <img> decoded,
    shown and not blank; the rendered DOM has the claim verdicts and the tables' cells of the
    CSVs. Skips without Chromium - except under CI=true, where it fails."""
    if CHROMIUM is None:
        message = "Chromium is not installed (Debian package `chromium`)"
        if CI:
            pytest.fail(f"{message}; CI=true requires the browser test to run")
        pytest.skip(message)
    html = quick_run.report.read_text()
    probed = tmp_path / "report.html"
    probed.write_text(html.replace("<head>", "<head>" + _PROBE, 1))
    proc = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--virtual-time-budget=10000",
            "--window-size=1400,2000",  # where claim 4's table was 407 px wider than its card
            "--dump-dom",
            probed.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )
    dom = proc.stdout
    match = re.search(r'<pre id="__probe">(.*?)</pre>', dom)
    assert match, f"no probe output; stderr:\n{proc.stderr[-3000:]}"
    result = json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert result["errors"] == []
    assert result["images"] == html.count("<img ") >= 6
    assert result["broken"] == []
    assert result["blank"] == []
    assert result["shown"] == result["images"]
    assert result["overflow"] == []  # no table wider than its card (claims, set-up, results)
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line and "rror" in line]
    assert console == []
    # what the browser rendered: the verdicts recomputed from the CSVs, and every table cell
    rendered = parse(dom)
    assert rendered.verdicts == _expected_verdicts(quick_run)
    _check_numbers(dom, quick_run)
    _check_gains(dom, quick_run)


def _check_gains(html: str, quick_run) -> None:
    """Every row of every gain table is in the report, its gain error equal to the CSV's."""
    import glob

    gains = pd.concat(
        pd.read_csv(f) for f in sorted(glob.glob(str(quick_run.results / "*/gain/*.csv")))
    )
    shown = {(g["system"], g["vfunction"], g["method"]): g["text"] for g in parse(html).gains}
    assert len(shown) == len(gains) > 0
    for _, r in gains.iterrows():
        text = shown[(r["system"], r["vfunction"], r["method"])].replace("−", "-")
        expected = float(r["gain_error"])
        assert (text == "–" and math.isnan(expected)) or math.isclose(
            float(text), expected, rel_tol=5e-4
        ), (r["system"], r["vfunction"], r["method"], text, expected)


@pytest.mark.slow
def test_report_has_the_local_optimality_section(quick_run):
    """The gain tables of the anchored systems, the skip reason of the mountain car, K*,
    the V_hat comparison, the figure, and one trajectories figure per representation."""
    html = quick_run.report.read_text()
    _check_gains(html, quick_run)
    assert 'id="lqr"' in html and "Local optimality (LQR)" in html
    assert "mountain_car_3d — its reward" in html  # skipped, with the reason
    assert 'class="lqr-values" data-system="pendulum"' in html
    assert 'alt="LQR gain error"' in html
    assert 'alt="trajectories pendulum on pchip"' in html
    assert 'alt="trajectories pendulum"' in html  # multilinear keeps the paper's figure
    assert not (quick_run.results / "mountain_car_3d" / "gain").exists()


@pytest.mark.slow
def test_a_method_subset_on_multilinear_reruns_stats_and_report_only(quick_run, tmp_path):
    """systems.<s>.representations.multilinear.methods: a system may run fewer methods on the
    paper's V-function (the smooth-reward variants and quick.yaml's 4-D systems do). Dropping
    two more re-runs only stats and report; the report shows the system without them."""
    from conftest import QUICK, snakemake

    work = tmp_path / "work"
    shutil.copytree(quick_run.workdir, work, symlinks=True)
    from pdtorch.config import MULTILINEAR_METHODS, representation_methods

    conf = yaml.safe_load(QUICK.read_text())
    before = representation_methods(conf, "mountain_car_3d", "multilinear")
    dropped = [m for m in before if m not in MULTILINEAR_METHODS][-2:]
    kept = [m for m in before if m not in dropped]
    reps = conf["systems"]["mountain_car_3d"].setdefault("representations", {})
    reps["multilinear"] = {"methods": kept}
    config = tmp_path / "subset.yaml"
    config.write_text(yaml.safe_dump(conf, sort_keys=False))
    dry = snakemake(work, "-n", "--cores", "2", configfile=config).stdout
    planned = set(re.findall(r"^(?:local)?rule (\w+):", dry, flags=re.M))
    assert planned == {"stats", "report", "all"}, dry[-2000:]
    snakemake(work, "--cores", "2", configfile=config)
    summary = pd.read_csv(work / "results" / conf["run"] / "summary.csv")
    mc = summary[(summary["system"] == "mountain_car_3d") & (summary["vfunction"] == "multilinear")]
    assert sorted(mc["method"]) == sorted(kept)
    other = summary[summary["system"] == "pendulum"]
    assert set(dropped) <= set(other["method"])
    html = (work / "reports" / conf["run"] / "report.html").read_text()

    def results_rows(system: str) -> list[str]:
        table = re.search(
            rf'<table class="results" data-system="{system}">(.*?)</table>', html, re.S
        )
        return re.findall(r'<tr class="[^"]*" data-method="(\w+)"', table.group(1))

    assert sorted(results_rows("mountain_car_3d")) == sorted(kept)
    assert set(dropped) <= set(results_rows("pendulum"))


# ---------------------------------------------------------------------------- claims, fast
_DEFAULT = {  # per method: avg-reward shift from discrete, ss error, chattering, evals/decision
    "discrete": (0.0, 0.5, 0.4, 9.0),
    "fine_grid": (0.5, 0.2, 0.3, 121.0),
    "chebyshev": (0.5, 0.1, 0.05, 10.0),
    "other": (0.2, 0.3, 0.3, 50.0),
}


CLAIM_SETTINGS = {"margin": 0.01, "confidence": 0.95}  # the schema's defaults


def _tables(spec: dict[str, dict], n: int = 30, seed: int = 0):
    """(summary, tests, episodes) of synthetic systems with a known answer to every claim.

    ``spec[system]`` overrides :data:`_DEFAULT` per method (a tuple, or ``None`` to leave the
    method out); chebyshev's average reward is fine_grid's + (its shift - fine_grid's) + tiny
    paired noise, so that "equal to fine_grid" is exactly that.
    """
    from pdtorch.stats import compare, summarize

    rng = np.random.default_rng(seed)
    rows = []
    for system, overrides in spec.items():
        params = {**_DEFAULT, **overrides}
        base = rng.normal(-2.0, 0.3, n)
        fg = (
            base + params["fine_grid"][0] + 0.01 * rng.normal(size=n)
            if params["fine_grid"]
            else None
        )
        for method, p in params.items():
            if p is None:
                continue
            shift, ss, chat, evals = p
            if method == "chebyshev" and fg is not None:
                reward = fg + (shift - params["fine_grid"][0]) + 0.0005 * rng.normal(size=n)
            elif method == "fine_grid":
                reward = fg
            else:
                reward = base + shift + 0.01 * rng.normal(size=n)
            for i in range(n):
                rows.append(
                    {
                        "system": system,
                        "method": method,
                        "vfunction": "multilinear",
                        "initial_state": i,
                        "avg_reward": reward[i],
                        # a horizon of 10 undiscounted steps: the return orders as the reward
                        "discounted_return": 10.0 * reward[i],
                        "ss_error": ss + 0.01 * rng.random(),
                        "chattering": chat + 0.01 * rng.random(),
                        "evals_per_decision": evals,
                        "success": True,
                        "ms_per_decision": 1.0,
                    }
                )
    episodes = pd.DataFrame(rows)
    return (
        summarize(episodes, seed=0, n_resamples=999),
        compare(episodes, seed=0, n_resamples=999),
        episodes,
    )


def _verdicts(spec, **kw):
    summary, tests, episodes = _tables(spec)
    kw = {**CLAIM_SETTINGS, **kw}
    return [c.verdict for c in claims.check_claims(summary, tests, episodes, list(spec), **kw)]


def test_every_claim_reproduced_on_every_system():
    assert _verdicts({"a": {}, "b": {}}) == ["reproduced"] * 4


def test_every_claim_partly_reproduced():
    worse = {
        "fine_grid": (-0.3, 0.7, 0.3, 121.0),  # below discrete in reward, above in ss error
        "chebyshev": (-0.1, 0.6, 0.5, 10.0),  # chatters more than both; 0.2 above fine_grid
    }
    assert _verdicts({"a": {}, "b": worse}) == ["partly reproduced (1 of 2 systems)"] * 4


def test_every_claim_not_reproduced():
    bad = {
        "fine_grid": (-0.3, 0.7, 0.3, 121.0),
        "chebyshev": (-0.6, 0.6, 0.5, 10.0),
    }
    assert _verdicts({"a": bad, "b": bad}) == ["not reproduced"] * 4


def test_every_claim_not_testable_without_chebyshev():
    """'Every paper method holds' cannot hold - nor fail - when a paper method was not run."""
    assert _verdicts({"a": {"chebyshev": None}}) == ["not testable"] * 4
    # without discrete, claims 1-3 are untestable, claim 4 still decided
    assert _verdicts({"a": {"discrete": None}}) == ["not testable"] * 3 + ["reproduced"]


def test_untestable_system_counts_as_not_holding():
    summary, tests, episodes = _tables({"a": {}, "b": {"chebyshev": None}})
    result = claims.check_claims(summary, tests, episodes, ["a", "b"], **CLAIM_SETTINGS)
    assert [c.verdict for c in result] == ["partly reproduced (1 of 2 systems)"] * 4
    assert all(c.untestable == ["b"] and "Not testable on b" in c.note for c in result)


def test_claim_4_needs_far_fewer_evaluations():
    summary, tests, episodes = _tables({"a": {"chebyshev": (0.5, 0.1, 0.05, 13.0)}})
    result = claims.check_claims(summary, tests, episodes, ["a"], **CLAIM_SETTINGS)
    assert result[3].verdict == "not reproduced"
    row = result[3].rows[0]
    assert row["equivalent"] == "yes" and row["evals_ratio"] == pytest.approx(13 / 121)
    assert row["control_equivalent"] == "no"  # the synthetic discrete is far below fine_grid


def test_claim_4_discrete_is_not_equivalent_to_fine_grid():
    """The old criterion (mean above fine_grid's unpaired CI) let a worse method pass."""
    # chebyshev 0.02 below fine_grid on every state: within fine_grid's unpaired CI of the mean
    # (half-width ~0.1 for 30 states of sd 0.3), but 1.3 % of |mean|, outside a 1 % margin
    summary, tests, episodes = _tables({"a": {"chebyshev": (0.48, 0.1, 0.05, 10.0)}})
    fg = summary.query("method == 'fine_grid'").iloc[0]
    ch = summary.query("method == 'chebyshev'").iloc[0]
    assert ch["mean_avg_reward"] >= fg["mean_ci_low"]  # the old criterion would pass it
    result = claims.check_claims(summary, tests, episodes, ["a"], **CLAIM_SETTINGS)
    row = result[3].rows[0]
    assert result[3].verdict == "not reproduced" and row["equivalent"] == "no"
    assert row["margin"] == pytest.approx(0.01 * abs(fg["mean_avg_reward"]))
    assert row["mean_diff_ci_high"] < -row["margin"]  # the paired CI shows why
    # a margin of 3 % makes the same tables equivalent
    result = claims.check_claims(summary, tests, episodes, ["a"], margin=0.03, confidence=0.95)
    assert result[3].verdict == "reproduced" and result[3].rows[0]["p_tost"] < claims.ALPHA


def test_direction_is_the_hodges_lehmann_shift_not_the_mean():
    """Most states better, a few much worse: the mean is lower, the HL shift higher. The claim
    and the report's marker follow the HL shift (the statistic that goes with the test)."""
    summary, tests, episodes = _tables({"a": {}})
    sel = (episodes["method"] == "chebyshev") & (episodes["initial_state"] < 3)
    episodes.loc[sel, "avg_reward"] -= 20.0  # three catastrophic episodes
    from pdtorch.stats import compare, find_test, summarize

    summary, tests = summarize(episodes, 0, n_resamples=999), compare(episodes, n_resamples=999)
    t = find_test(tests, "a", "chebyshev", "discrete")
    assert t["mean_diff"] < 0 < t["hl_shift"] and t["p_holm"] < claims.ALPHA
    claim_1 = claims.check_claims(summary, tests, episodes, ["a"], **CLAIM_SETTINGS)[0]
    row = next(r for r in claim_1.rows if r["method"] == "chebyshev")
    assert row["holds"] and row["value"] < row["baseline_value"]
    # the row is flagged, the note names it and the criterion says which statistic decides
    assert row["disagrees"] and not any(r["disagrees"] for r in claim_1.rows if r is not row)
    assert "⚑ a: chebyshev" in claim_1.note and "the shift decides" in claim_1.note
    assert "Hodges–Lehmann shift of the paired differences decides" in claim_1.criterion


def test_an_underpowered_claim_is_not_testable_not_a_failure():
    """n = 6 pairs, 5 comparisons per Holm family: the smallest adjusted p is 5 * 2 / 2**6 =
    0.156 >= 0.05, so claims 1-3 can neither hold nor fail; claim 4's one-sided tests reach
    2**-6 = 0.016 and still decide. Before, claims 1-3 read 'not reproduced'."""
    summary, tests, episodes = _tables({"a": {}}, n=6)
    result = claims.check_claims(summary, tests, episodes, ["a"], **CLAIM_SETTINGS)
    expected = "not testable (underpowered: n = 6, smallest p = 0.16)"
    assert [c.verdict for c in result] == [expected] * 3 + ["reproduced"]
    assert all(c.css == "not-testable" and "Underpowered on a (n = 6" in c.note for c in result[:3])
    assert all(r["p_holm"] >= claims.ALPHA for c in result[:3] for r in c.rows)
    # beside a system that decides, the underpowered one counts as not holding
    summary, tests, episodes = _tables({"a": {}}, n=30)
    small = _tables({"b": {}}, n=6)
    big = (summary, tests, episodes)
    both = [pd.concat([x, y], ignore_index=True) for x, y in zip(big, small, strict=True)]
    result = claims.check_claims(*both, ["a", "b"], **CLAIM_SETTINGS)
    assert result[0].verdict == "partly reproduced (1 of 2 systems)"
    assert "Underpowered on b" in result[0].note and "Counted as not holding" in result[0].note


def test_claim_verdict_rule():
    assert claims.verdict({}) == "not testable"
    assert claims.verdict({"a": None}) == "not testable"
    assert claims.verdict({"a": True, "b": True}) == "reproduced"
    assert (
        claims.verdict({"a": True, "b": False, "c": None}) == "partly reproduced (1 of 3 systems)"
    )
    assert claims.verdict({"a": False, "b": None}) == "not reproduced"


def test_claim_4_says_when_the_margin_accepts_discrete_too():
    """Equivalence is reported beside the same TOST for discrete: a margin that accepts the
    method claim 1 calls worse is flagged as uninformative (the verdict's criterion is kept)."""
    close = {"discrete": (0.495, 0.2, 0.3, 9.0)}  # 0.005 below fine_grid: inside a 1 % margin
    summary, tests, episodes = _tables({"a": close})
    claim_4 = claims.check_claims(summary, tests, episodes, ["a"], **CLAIM_SETTINGS)[3]
    row = claim_4.rows[0]
    assert row["equivalent"] == "yes" and row["control_equivalent"] == "yes"
    assert "accepts discrete as equivalent" in claim_4.note
    tight = claims.check_claims(summary, tests, episodes, ["a"], margin=0.001, confidence=0.95)[3]
    assert tight.rows[0]["control_equivalent"] == "no" and "accepts discrete" not in tight.note


def _with_representation(spec, rep_spec, rep="pchip"):
    """Synthetic tables of two representations: multilinear from ``spec``, ``rep`` from
    ``rep_spec`` (on the same initial states), summarised and tested together."""
    from pdtorch.stats import compare, summarize

    _, _, ml = _tables(spec)
    _, _, other = _tables(rep_spec, seed=1)
    other["vfunction"] = rep
    episodes = pd.concat([ml, other], ignore_index=True)
    return (
        summarize(episodes, seed=0, n_resamples=999),
        compare(episodes, seed=0, n_resamples=999),
        episodes,
    )


def test_claims_on_multilinear_do_not_change_with_other_representations():
    alone = _tables({"a": {}, "b": {}})
    mixed = _with_representation({"a": {}, "b": {}}, {"a": {"chebyshev": (-0.6, 0.6, 0.5, 10.0)}})
    before = claims.check_claims(*alone, ["a", "b"], **CLAIM_SETTINGS)
    after = claims.check_claims(*mixed, ["a", "b"], **CLAIM_SETTINGS)
    assert [c.verdict for c in after] == [c.verdict for c in before] == ["reproduced"] * 4
    for b, a in zip(before, after, strict=True):
        assert pd.DataFrame(a.rows).equals(pd.DataFrame(b.rows))
        assert a.note == b.note and a.columns == b.columns
    # on pchip (only system a, chebyshev worse than discrete): its own verdicts
    on_rep = claims.check_claims(*mixed, ["a"], **CLAIM_SETTINGS, vfunction="pchip")
    assert [c.verdict for c in on_rep] == ["not reproduced"] * 4
    assert all(r["system"] == "a" for c in on_rep for r in c.rows)


def test_claims_on_a_representation_without_a_needed_method_are_not_testable():
    mixed = _with_representation({"a": {}}, {"a": {"discrete": None}})
    on_rep = claims.check_claims(*mixed, ["a"], **CLAIM_SETTINGS, vfunction="pchip")
    assert [c.verdict for c in on_rep] == ["not testable"] * 3 + ["reproduced"]
    assert all(c.missing == {"a": ["discrete"]} for c in on_rep[:3]) and on_rep[3].missing == {}


def test_trajectory_figure_reads_as_a_figure_should():
    """Units on every label, angles on [-π, π] without the wrap's vertical jump, a map's time
    axis in steps, and the paper's methods drawn in front of the others."""
    from pdtorch import systems
    from pdtorch.report import plots as figures

    methods = ["cem", "discrete", "monte_carlo", "fine_grid", "chebyshev"]
    t = np.arange(41)
    angle = np.angle(np.exp(1j * (3.0 + 0.05 * t)))  # crosses +π -> -π once
    runs = {
        m: {"states": np.stack([angle, np.ones(41)], 1), "actions": np.zeros((40, 1))}
        for m in methods
    }
    pend = systems.make("pendulum")
    fig = figures.trajectories(
        "pendulum", pend.state_names, pend.periodic, pend.action_names, pend.dt, runs,
        figures.palette(methods), state_units=pend.state_units,
        action_units=pend.action_units, time_unit=pend.time_unit,
    )  # fmt: skip
    axes = fig.axes
    assert [a.get_ylabel() for a in axes] == ["θ (rad)", "θ̇ (rad/s)", "voltage (V)"]
    assert axes[-1].get_xlabel() == "time (s)" and axes[0].get_ylim()[1] < 3.5
    line = axes[0].get_lines()[0]
    y = np.asarray(line.get_ydata(), float)
    finite = np.isfinite(y)
    assert not finite.all() and np.nanmax(np.abs(np.diff(y))) < 1.0  # no jump drawn
    drawn = [ln.get_label() for ln in axes[0].get_lines()]
    assert drawn[-3:] == ["discrete", "fine_grid", "chebyshev"]  # in front
    width = {ln.get_label(): ln.get_linewidth() for ln in axes[0].get_lines()}
    assert min(width[m] for m in figures.FRONT) > max(width["cem"], width["monte_carlo"])
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:3] == ["discrete", "fine_grid", "chebyshev"]
    car = systems.make("mountain_car_3d")
    runs = {"discrete": {"states": np.zeros((11, 4)), "actions": np.zeros((10, 2))}}
    fig = figures.trajectories(
        "mountain_car_3d", car.state_names, car.periodic, car.action_names, car.dt, runs,
        figures.palette(["discrete"]), state_units=car.state_units,
        action_units=car.action_units, time_unit=car.time_unit,
    )  # fmt: skip
    assert fig.axes[-1].get_xlabel() == "time (steps)"
    assert [a.get_ylabel() for a in fig.axes][:4] == [
        "x",
        "y",
        "x\u0307 (1/step)",
        "y\u0307 (1/step)",
    ]
    import matplotlib.pyplot as plt

    plt.close("all")


def test_the_distributions_figure_is_the_same_in_every_render():
    """seaborn's stripplot jitters with np.random's global state: seeded per figure, so a rerun
    writes the same PNG (and the caller's global state is left as it was)."""
    import io

    import numpy as np
    import pandas as pd

    from pdtorch.report import plots

    rng = np.random.default_rng(1)
    episodes = pd.DataFrame(
        {
            "system": ["pendulum"] * 40,
            "method": ["discrete"] * 20 + ["fine_grid"] * 20,
            "avg_reward": rng.normal(size=40),
        }
    )
    colors = {"discrete": "#333333", "fine_grid": "#1f77b4"}

    def png() -> bytes:
        fig = plots.distributions(episodes, ["pendulum"], ["discrete", "fine_grid"], colors)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", metadata={"Software": None})
        plots.plt.close(fig)
        return buf.getvalue()

    np.random.seed(5)  # noqa: NPY002
    before = np.random.random()  # noqa: NPY002
    np.random.seed(5)  # noqa: NPY002
    first = png()
    assert np.random.random() == before  # noqa: NPY002 - the caller's state restored
    assert png() == first  # after another draw: the same figure
