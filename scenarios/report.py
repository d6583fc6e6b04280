"""What ``tiremodel run`` leaves for people and CI servers: ``index.html``, ``report.json`` and JUnit XML."""

from __future__ import annotations

import datetime
import html
import json
import os
import platform
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .runner import ScenarioRun, report_stems

__all__ = ["machine", "write_html", "write_json", "write_junit"]

_ORDER = {"error": 0, "fail": 1, "pass": 2}


def machine() -> dict[str, str]:
    """Where and with what the scenarios ran: host, platform, CPUs, Python and the versions of the toolkit's parts."""
    from importlib import metadata

    def version(dist: str) -> str:
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            return "not installed"

    return {"host": platform.node(), "platform": platform.platform(), "processor": platform.machine(),
            "cpus": str(os.cpu_count()), "python": platform.python_version(), "tiremodel": version("tiremodel"),
            "casadi": version("casadi"), "numpy": version("numpy"), "control": version("control"),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}


def write_json(runs: Sequence[ScenarioRun], path: Path) -> None:
    """``report.json``: one object per scenario (figures that do not apply are null: strict JSON)."""
    rows = [vars(r) for r in runs]
    path.write_text(json.dumps(rows, indent=2, allow_nan=False, default=str) + "\n")


def write_junit(runs: Sequence[ScenarioRun], path: Path) -> None:
    """JUnit XML: one testcase per scenario; a broken bound is a failure, a bad file or a solver failure an error."""
    files = [Path(r.file) for r in runs]
    stems = report_stems(files)
    suite = ET.Element("testsuite", name="tiremodel run", tests=str(len(runs)),
                       failures=str(sum(r.status == "fail" for r in runs)),
                       errors=str(sum(r.status == "error" for r in runs)), skipped="0",
                       time=f"{sum(r.seconds for r in runs):.3f}",
                       timestamp=datetime.datetime.now().isoformat(timespec="seconds"), hostname=platform.node())
    for run, f in zip(runs, files):
        stem = stems[f]
        folder, _, _ = stem.rpartition("/")
        case = ET.SubElement(suite, "testcase", classname="scenarios" + ("." + folder.replace("/", ".") if folder
                                                                         else ""),
                             name=Path(run.file).name, file=run.file, time=f"{run.seconds:.3f}")
        if run.status == "fail":
            failed = [c for c in run.checks if c.endswith("FAIL")]
            node = ET.SubElement(case, "failure", message="; ".join(failed), type="ExpectationFailed")
            node.text = "\n".join(run.checks)
        elif run.status == "error":
            kind = "SolverError" if run.code == 3 else "BadInput"
            node = ET.SubElement(case, "error", message=run.message, type=kind)
            node.text = run.message
        if run.checks and run.status != "error":
            ET.SubElement(case, "system-out").text = "\n".join([run.name, *run.checks])
    root = ET.Element("testsuites")
    root.append(suite)
    tree = ET.ElementTree(root)
    ET.indent(tree)
    path.parent.mkdir(parents=True, exist_ok=True)
    tree.write(path, encoding="utf-8", xml_declaration=True)


def _summary_html(run: ScenarioRun) -> str:
    s = run.summary
    if not s:
        return ""
    if s.get("type") == "optimal_control":
        h = s.get("hybrid") or {}

        def num(v: Any, unit: str, fmt: str = ".3f") -> str:
            return "—" if v is None else f"{v:{fmt}} {unit}"

        items = [("objective", s.get("objective")),
                 ("plan (smooth model)", f"{num(s.get('stopping_distance_m'), 'm')} in "
                                         f"{num(s.get('stopping_time_s'), 's')}"),
                 ("hybrid replay", f"{num(h.get('stopping_distance_m'), 'm')} in {num(h.get('stopping_time_s'), 's')},"
                                   f" traction {num(100 * h['traction_fraction'] if h.get('traction_fraction') is not None else None, '%', '.1f')}"),
                 ("ideal / locked wheel", f"{num(s.get('ideal_distance_m'), 'm')} / "
                                          f"{num(s.get('locked_wheel_distance_m'), 'm')}"),
                 ("IPOPT", f"{s.get('status')}, {s.get('iterations')} iterations, "
                           f"{num(s.get('solve_time_s'), 's')}, traction margin {s.get('traction_margin')}")]
    else:
        st = s.get("step_time_ms") or s.get("solve_time_ms") or {}
        items = [("controller", s.get("type")), ("design", s.get("design")),
                 ("steps / failures / capped", f"{s.get('steps')} / {s.get('failures')} / {s.get('capped', 0)}"),
                 ("step time", f"median {st.get('median', 0):.3g} ms, p99 {st.get('p99', 0):.3g} ms, "
                                f"max {st.get('max', 0):.3g} ms")]
    return "<table class='summary'>" + "".join(
        f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in items if v is not None
    ) + "</table>"


_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
table.results { border-collapse: collapse; width: 100%; }
table.results td, table.results th { border: 1px solid #ccc; padding: 4px 8px; text-align: left; vertical-align: top; }
tr.error td.status { background: #f4c7c3; } tr.fail td.status { background: #fce8b2; }
tr.pass td.status { background: #b7e1cd; }
section.scenario { border-top: 1px solid #aaa; margin-top: 2em; padding-top: 1em; }
section.scenario img { max-width: 100%; height: auto; }
table.summary th { text-align: left; padding-right: 1em; font-weight: 600; }
pre { white-space: pre-wrap; }
"""


_IMAGE_CHECK = """<script>
window.addEventListener("load", function () {
  var images = document.images, loaded = 0;
  for (var i = 0; i < images.length; i++) { if (images[i].complete && images[i].naturalWidth > 0) loaded++; }
  document.body.setAttribute("data-images", loaded + " of " + images.length + " loaded");
});
</script>"""
"""Marks the page once loaded with how many of its figures loaded (``<body data-images="24 of 24 loaded">``)."""


def write_html(runs: Sequence[ScenarioRun], directory: Path) -> Path:
    """``DIR/index.html``: the table of results, failures first, then each scenario with its figure inline.

    Every figure is a file in ``DIR`` referenced by a relative path; the page
    loads nothing from the network.
    """
    ordered = sorted(runs, key=lambda r: (_ORDER[r.status], r.file))
    info = machine()
    n = {k: sum(r.status == k for r in runs) for k in _ORDER}
    out = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
           "<title>tiremodel scenario report</title>", f"<style>{_STYLE}</style></head><body>",
           "<h1>Scenario report</h1>",
           f"<p>{n['pass']} passed, {n['fail']} failed, {n['error']} errors of {len(runs)} scenarios.</p>",
           "<table class='results'><tr><th>status</th><th>scenario</th><th>file</th><th>checks</th>"
           "<th>time</th></tr>"]
    for i, r in enumerate(ordered):
        checks = html.escape(r.message) if r.status == "error" else "<br>".join(html.escape(c) for c in r.checks)
        out.append(f"<tr class='{r.status}'><td class='status'>{r.status.upper()}</td>"
                   f"<td><a href='#s{i}'>{html.escape(r.name or Path(r.file).stem)}</a></td>"
                   f"<td>{html.escape(r.file)}</td><td>{checks}</td><td>{r.seconds:.2f} s</td></tr>")
    out.append("</table>")
    for i, r in enumerate(ordered):
        out.append(f"<section class='scenario' id='s{i}'><h2>{r.status.upper()}: "
                   f"{html.escape(r.name or Path(r.file).stem)}</h2><p><code>{html.escape(r.file)}</code>"
                   f"{' (' + html.escape(r.kind.replace('_', ' ')) + ')' if r.kind else ''}</p>")
        if r.description:
            out.append(f"<p>{html.escape(r.description)}</p>")
        if r.status == "error":
            out.append(f"<pre>{html.escape(r.message)}</pre>")
        else:
            out.append("<ul>" + "".join(f"<li>{html.escape(c)}</li>" for c in r.checks) + "</ul>")
        out.append(_summary_html(r))
        for note in r.notes:
            out.append(f"<p class='note'>note: {html.escape(note)}</p>")
        if "figure" in r.outputs:
            out.append(f"<img src='{html.escape(r.outputs['figure'])}' alt='figure of {html.escape(r.file)}'>")
        links = [f"<a href='{html.escape(v)}'>{html.escape(k)}</a>" for k, v in r.outputs.items() if k != "figure"]
        if links:
            out.append("<p>files: " + ", ".join(links) + "</p>")
        out.append("</section>")
    out.append("<h2>Machine</h2><table class='summary'>" + "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in info.items()) + "</table>")
    out.append(_IMAGE_CHECK)
    out.append("</body></html>")
    path = directory / "index.html"
    path.write_text("\n".join(out) + "\n", encoding="utf-8")
    return path
