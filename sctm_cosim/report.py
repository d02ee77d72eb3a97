"""``report.html``: one self-contained file that shows a run folder to someone who has only it.

Everything is inside the file (figures and the animation as data URIs, the style inline; no
script, no server, no network): the summary, every figure of the folder, the animation if the
folder has one, and the command that reproduces the run.
"""

from __future__ import annotations

import base64
import html
import shlex
from pathlib import Path
from typing import Any, Iterable

from .atomic import atomic_write_text
from .results import ANIMATION_FILE, REPORT_FILE, read_run

FIGURE_ORDER = ("strobe.png", "xy.png", "states.png", "velocities.png", "laws.png", "fitness.png",
                "front.png", "single_laws.png")
"""Figures in this order first, then any other PNG of the folder by name."""

_STYLE = """body{font-family:system-ui,sans-serif;max-width:60em;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}
th{background:#f3f3f3}img{max-width:100%;border:1px solid #eee;margin:.5em 0}
code,pre{background:#f6f6f6;padding:.1em .3em}.bad{color:#b00020;font-weight:bold}.good{color:#1b5e20}"""


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _number(value: Any) -> str:
    """A summary value as text: floats to 6 significant digits, None as a dash."""
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _rows(pairs: Iterable[tuple[str, Any]]) -> str:
    return "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in pairs)


def _summary_rows(s: dict[str, Any]) -> list[tuple[str, str]]:
    """The summary's numbers a reader looks for first, as (label, text)."""
    fit = s.get("fitness") or {}
    pos, vel = s.get("final_position_error") or {}, s.get("final_velocity") or {}
    clr = s.get("clearance") or {}
    conv = s.get("convergence") or {}
    rows = [("fitness, eq. (30)", _number(fit.get("total"))), ("tracking", _number(fit.get("tracking"))),
            ("penalty", _number(fit.get("penalty"))), ("penalised samples", _number(s.get("collisions"))),
            ("switches", _number(s.get("switches"))),
            ("final |q - q_d|", ", ".join(f"{k} {_number(v)}" for k, v in pos.items())),
            ("final |q'|", ", ".join(f"{k} {_number(v)}" for k, v in vel.items())),
            ("exact minimum clearance [m]", f"{_number(s.get('min_clearance'))} at t = "
                                            f"{_number(clr.get('time'))} s ({clr.get('link') or '–'})"),
            ("collision-free", _number(s.get("collision_free")))]
    if conv:
        rows += [("converged (tolerance)", f"{conv.get('converged')} ({_number(conv.get('tolerance'))})"),
                 ("meets the targets in every variant", _number(conv.get("meets_targets")))]
    for key, label in (("profile", "profile"), ("seed", "seed"), ("generations", "generations"),
                       ("evaluations", "evaluations"), ("wall_time_s", "wall time [s]"),
                       ("evaluations_per_second", "evaluations / s"), ("workers", "workers")):
        if s.get(key) is not None:
            rows.append((label, _number(s[key])))
    versions = s.get("versions") or {}
    if versions:
        rows.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items())))
    if s.get("error"):
        rows.append(("error", str(s["error"])))
    return rows


def reproduce_command(run_dir: Path, summary: dict[str, Any]) -> str:
    """The command that makes this folder's result again from its own scenario.toml: `run` with
    the stored profile, seed, generations and seed schedules' files (``init_from``: the same files
    give the same run; their ``laws_sha256`` says whether they still hold the same schedules), or
    `simulate` of its best_sequence.csv."""
    scenario = str(run_dir / "scenario.toml")
    if summary.get("profile") is not None and summary.get("seed") is not None:
        args = ["sctm-cosim", "run", scenario, "--profile", str(summary["profile"]), "--seed", str(summary["seed"])]
        if summary.get("generations") is not None:
            args += ["--generations", str(summary["generations"])]
        for seed in summary.get("init_from") or []:
            args += ["--init-from", str(seed.get("file"))]
        return shlex.join(args)
    return shlex.join(["sctm-cosim", "simulate", scenario, "--sequence", str(run_dir / "best_sequence.csv")])


def _figures(run_dir: Path) -> list[Path]:
    pngs = {p.name: p for p in run_dir.glob("*.png") if p.is_file()}
    first = [pngs.pop(n) for n in FIGURE_ORDER if n in pngs]
    return first + [pngs[n] for n in sorted(pngs)]


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def report_html(run_dir: str | Path) -> str:
    """The report of a complete run folder as HTML text (RunDirError if it is not one)."""
    run = read_run(run_dir)
    folder, s = run.run_dir, run.summary
    title = f"{run.scenario.name}: {folder.name}"
    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{_esc(title)}</title>"
             f"<style>{_STYLE}</style></head><body>", f"<h1>{_esc(title)}</h1>",
             f"<p>{_esc(run.scenario.description)}</p>"]
    conv = (s.get("convergence") or {}).get("converged")
    if conv is not None:
        cls, text = ("good", "step-converged") if conv else ("bad", "NOT step-converged: do not report it as "
                                                                     "meeting the targets")
        parts.append(f"<p class=\"{cls}\">{_esc(text)}</p>")
    parts.append(f"<h2>Summary</h2><table>{_rows(_summary_rows(s))}</table>")
    parts.append(f"<h2>Reproduce</h2><pre><code>{_esc(reproduce_command(folder, s))}</code></pre>")
    animation = folder / ANIMATION_FILE
    if animation.is_file():
        parts.append(f"<h2>Animation</h2><img alt=\"animation\" src=\"{_data_uri(animation, 'image/gif')}\">")
    figures = _figures(folder)
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [f"<figure><img alt=\"{_esc(p.stem)}\" src=\"{_data_uri(p, 'image/png')}\">"
                  f"<figcaption>{_esc(p.name)}</figcaption></figure>" for p in figures]
    parts.append(f"<p><small>created {_esc(s.get('created'))} by sctm-cosim "
                 f"{_esc((s.get('versions') or {}).get('sctm_cosim'))}</small></p></body></html>\n")
    return "\n".join(parts)


def write_report(run_dir: str | Path) -> Path:
    """Write (or rewrite) ``report.html`` in a complete run folder, atomically."""
    text = report_html(run_dir)
    path = Path(run_dir) / REPORT_FILE
    atomic_write_text(path, text)
    return path
