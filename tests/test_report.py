"""The HTML report: self-contained, numbers equal to the CSVs, claims, renders in Chromium."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

from pdtorch.report import claims

CHROMIUM = next(
    (shutil.which(b) for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)),
    None,
)


class _Collector(HTMLParser):
    """Every tag's attributes, and the numbers of the results tables with their text."""

    def __init__(self):
        super().__init__()
        self.attrs: list[tuple[str, dict]] = []
        self.numbers: list[dict] = []
        self._system = self._method = self._baseline = None
        self._span: dict | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.attrs.append((tag, a))
        if tag == "table":
            self._system = a.get("data-system")
        elif tag == "tr":
            self._method = a.get("data-method")
        elif tag == "td":
            self._baseline = a.get("data-baseline")
        elif tag == "span" and "num" in (a.get("class") or "").split() and self._system:
            self._span = {
                **a,
                "system": self._system,
                "method": self._method,
                "baseline": self._baseline,
                "text": "",
            }

    def handle_data(self, data):
        if self._span is not None:
            self._span["text"] += data

    def handle_endtag(self, tag):
        if tag == "span" and self._span is not None:
            self.numbers.append(self._span)
            self._span = None
        elif tag == "table":
            self._system = None


def parse(html: str) -> _Collector:
    c = _Collector()
    c.feed(html)
    return c


@pytest.mark.slow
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


@pytest.mark.slow
def test_results_table_numbers_equal_the_csvs(quick_run):
    summary = pd.read_csv(quick_run.results / "summary.csv")
    tests = pd.read_csv(quick_run.results / "tests.csv")
    numbers = parse(quick_run.report.read_text()).numbers
    systems = [s for s, c in quick_run.config["systems"].items() if c.get("evaluation")]
    seen = set()
    for n in numbers:
        if n["data-col"] == "p_holm":
            row = tests[
                (tests["system"] == n["system"])
                & (tests["method"] == n["method"])
                & (tests["baseline"] == n["baseline"])
            ]
        else:
            row = summary[(summary["system"] == n["system"]) & (summary["method"] == n["method"])]
        assert len(row) == 1, n
        expected = float(row.iloc[0][n["data-col"]])
        value = float(n["data-value"])
        assert value == expected or (math.isnan(value) and math.isnan(expected)), n
        shown = float(n["text"].replace("−", "-")) / float(n["data-scale"])
        digits = int(n["data-digits"])
        assert math.isclose(shown, expected, rel_tol=0.51 * 10 ** (1 - digits), abs_tol=1e-300), n
        seen.add((n["system"], n["method"], n["data-col"], n["baseline"]))
    # every system x method has its row, with every column
    for s in systems:
        for m in quick_run.config["methods"]:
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


@pytest.mark.slow
def test_report_states_every_claim(quick_run):
    html = quick_run.report.read_text()
    for k in range(1, 5):
        block = html[html.index(f'id="claim{k}"') :]
        verdict = re.search(r'class="verdict">([^<]+)<', block).group(1)
        assert verdict.startswith(
            ("reproduced", "partly reproduced", "not reproduced", "not testable")
        )
    assert "Provenance" in html and "snakemake" in html and "torch" in html


@pytest.mark.slow
@pytest.mark.skipif(
    CHROMIUM is None, reason="Chromium is not installed (Debian package `chromium`)"
)
def test_report_renders_in_headless_chromium(quick_run, tmp_path):
    """Open the report (file://) in headless Chromium: no console errors, every <img> decoded."""
    probe = (
        "<script>window.__errors=[];"
        "window.addEventListener('error',e=>__errors.push(String(e.message||e.target&&e.target.src||e)),true);"
        "const _ce=console.error;console.error=(...a)=>{__errors.push(a.join(' '));_ce(...a)};"
        "window.addEventListener('load',()=>{const imgs=[...document.images];"
        "const r={errors:__errors,images:imgs.length,"
        "broken:imgs.filter(i=>!(i.complete&&i.naturalWidth>0)).map(i=>i.alt)};"
        "const p=document.createElement('pre');p.id='__probe';p.textContent=JSON.stringify(r);"
        "document.body.appendChild(p);});</script>"
    )
    html = quick_run.report.read_text()
    probed = tmp_path / "report.html"
    probed.write_text(html.replace("<head>", "<head>" + probe, 1))
    proc = subprocess.run(
        [
            CHROMIUM,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-logging=stderr",
            "--virtual-time-budget=10000",
            "--dump-dom",
            probed.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    match = re.search(r'<pre id="__probe">(.*?)</pre>', proc.stdout)
    assert match, f"no probe output; stderr:\n{proc.stderr[-3000:]}"
    result = json.loads(match.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert result["errors"] == []
    assert result["images"] == html.count("<img ")
    assert result["broken"] == []
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line and "rror" in line]
    assert console == []


# ---------------------------------------------------------------------------- claims, fast
def _synthetic(cheb_shift: float, cheb_evals: float = 10.0):
    """Tables of one system where chebyshev's avg reward is discrete's + cheb_shift."""
    rng = np.random.default_rng(0)
    base = rng.normal(-2.0, 0.3, 30)
    rows = []
    for method, shift, ss, chat, evals in [
        ("discrete", 0.0, 0.5, 0.4, 9.0),
        ("fine_grid", 0.5, 0.2, 0.3, 121.0),
        ("chebyshev", cheb_shift, 0.1, 0.05, cheb_evals),
    ]:
        for i, b in enumerate(base):
            rows.append(
                {
                    "system": "sys",
                    "method": method,
                    "initial_state": i,
                    "avg_reward": b + shift + 0.01 * rng.normal(),
                    "ss_error": ss + 0.01 * rng.random(),
                    "chattering": chat + 0.01 * rng.random(),
                    "evals_per_decision": evals,
                    "success": True,
                    "ms_per_decision": 1.0,
                }
            )
    episodes = pd.DataFrame(rows)
    from pdtorch.stats import compare, summarize

    return summarize(episodes, seed=0, n_resamples=999), compare(episodes), episodes


def test_claims_reproduced_when_chebyshev_is_better():
    verdicts = [c.verdict for c in claims.check_claims(*_synthetic(0.5), ["sys"])]
    assert verdicts == ["reproduced"] * 4


def test_claims_not_reproduced_when_chebyshev_is_worse():
    result = claims.check_claims(*_synthetic(-0.5), ["sys"])
    assert result[0].verdict == "not reproduced"  # chebyshev worse than discrete
    assert result[3].verdict == "not reproduced"  # and significantly worse than fine_grid


def test_claim_4_needs_far_fewer_evaluations():
    result = claims.check_claims(*_synthetic(0.5, cheb_evals=100.0), ["sys"])
    assert result[3].verdict == "not reproduced"
    assert result[3].rows[0]["evals"] == 100.0


def test_claims_not_testable_without_chebyshev():
    summary, tests, episodes = _synthetic(0.5)
    keep = summary["method"] != "chebyshev"
    result = claims.check_claims(
        summary[keep],
        tests[tests["method"] != "chebyshev"],
        episodes[episodes["method"] != "chebyshev"],
        ["sys"],
    )
    assert [c.verdict for c in result][2:] == ["not testable", "not testable"]
