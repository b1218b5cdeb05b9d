"""``stewart sweep report DIR``: figures and a markdown report from a sweep's rows.

What it writes into DIR (every file atomically, ``stewart.runs.output_file``):

* ``heatmaps.png`` (with γ and λ as grid factors): per (γ, λ) cell the median
  last-5 s leg RMS error and tracking settling time over the cell's runs that
  did not diverge, the largest peak force and the fraction diverged — one row
  of panels per controller kind when the kind is a factor;
* ``distributions.png``: each metric's distribution per level of every other
  grid factor (box plots), and against every Monte-Carlo factor (scatter);
* ``report.md``: the counts, the stable region (the cells where no run
  diverged), the worst-case last-5 s error, the 10 worst runs with their
  factors (each reproducible by ``stewart sweep rerun DIR INDEX``), and a
  first-order sensitivity ranking of the factors.

The ranking (docs/sweeps.md, "reports"): for Monte-Carlo factors, the
squared standardized regression coefficients of a linear fit of the metric
on the sample (a first-order index when the fit explains most of the
variance; R² is printed so the reader can judge), and for grid factors of a
full factorial the first-order (main-effect) index ``Var(E[Y | X_i]) / Var(Y)``
computed from the level means.  Both over the runs that did not diverge,
within each controller kind.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .store import SweepStore, read_rows
from .study import Study

__all__ = ["write_report", "sensitivity_ranking", "main_effects", "worst_runs", "METRICS"]

#: (summary key, label with unit, scale to the label's unit) of the reported metrics.
METRICS: tuple[tuple[str, str, float], ...] = (
    ("leg_rms_error_last_5s_m", "last-5 s leg RMS error [mm]", 1e3),
    ("tracking_settling_time_s", "tracking settling time [s]", 1.0),
    ("peak_leg_force_n", "peak leg force [N]", 1.0),
    ("leg_rms_error_m", "leg RMS error, whole run [mm]", 1e3),
)

GAMMA, LAM, KIND = "controller.gamma", "controller.lam_per_s", "controller.kind"


def _column(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    return np.array([np.nan if r.get(key) is None else float(r[key]) for r in rows])


def _ok(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in rows if r["status"] == "ok"]


def _groups(rows: Sequence[Mapping[str, Any]], study: Study) -> dict[str, list[Mapping[str, Any]]]:
    """Rows by controller kind (one group ``"all"`` if the kind is not a factor)."""
    if any(f.key == KIND for f in study.factors):
        out: dict[str, list[Mapping[str, Any]]] = {}
        for r in rows:
            out.setdefault(str(r[KIND]), []).append(r)
        return out
    return {str(study.settings["controller.kind"]): list(rows)}


def sensitivity_ranking(rows: Sequence[Mapping[str, Any]], factors: Sequence[str],
                        metric: str) -> tuple[list[tuple[str, float, float]], float | None]:
    """Monte-Carlo factors ranked by squared standardized regression coefficient.

    Returns ``([(factor, SRC², Spearman ρ), ...] best first, R² of the fit)`` over
    the rows with a finite metric; empty with fewer than ``len(factors) + 3`` rows.
    """
    from scipy import stats

    y = _column(rows, metric)
    X = np.column_stack([_column(rows, f) for f in factors]) if factors else np.zeros((len(y), 0))
    keep = np.isfinite(y) & np.all(np.isfinite(X), axis=1)
    y, X = y[keep], X[keep]
    if not factors or y.size < len(factors) + 3 or float(np.std(y)) == 0.0:
        return [], None
    sx = X.std(axis=0)
    Z = np.where(sx > 0, (X - X.mean(axis=0)) / np.where(sx > 0, sx, 1.0), 0.0)
    zy = (y - y.mean()) / y.std()
    A = np.column_stack([Z, np.ones(y.size)])
    coef, *_ = np.linalg.lstsq(A, zy, rcond=None)
    fit = A @ coef
    r2 = 1.0 - float(np.sum((zy - fit) ** 2) / np.sum(zy ** 2))
    out = []
    for j, f in enumerate(factors):
        rho = float(stats.spearmanr(X[:, j], y).statistic) if sx[j] > 0 else 0.0
        out.append((f, float(coef[j] ** 2), rho))
    out.sort(key=lambda t: -t[1])
    return out, r2


def main_effects(rows: Sequence[Mapping[str, Any]], factors: Sequence[str],
                 metric: str) -> list[tuple[str, float]]:
    """Grid factors ranked by first-order index ``Var(E[Y | X_i]) / Var(Y)``."""
    y = _column(rows, metric)
    keep = np.isfinite(y)
    if keep.sum() < 3 or float(np.var(y[keep])) == 0.0:
        return []
    total = float(np.var(y[keep]))
    out = []
    for f in factors:
        levels = [r.get(f) for r, k in zip(rows, keep, strict=True) if k]
        vals = y[keep]
        means = {}
        for lv in set(map(repr, levels)):
            sel = np.array([repr(v) == lv for v in levels])
            means[lv] = (float(vals[sel].mean()), int(sel.sum()))
        if len(means) < 2:
            continue
        mu = float(vals.mean())
        var = sum(n * (m - mu) ** 2 for m, n in means.values()) / vals.size
        out.append((f, var / total))
    out.sort(key=lambda t: -t[1])
    return out


def worst_runs(rows: Sequence[Mapping[str, Any]], n: int = 10) -> list[Mapping[str, Any]]:
    """The ``n`` worst runs: failed, errored and diverged first, then by last-5 s error."""
    rank = {"failed": 0, "error": 1, "diverged": 2, "ok": 3}

    def key(r: Mapping[str, Any]) -> tuple[int, float]:
        e = r.get("leg_rms_error_last_5s_m")
        return rank.get(str(r["status"]), 3), -(float(e) if e is not None else math.inf)

    return sorted(rows, key=key)[:n]


def _fmt(v: Any, scale: float = 1.0, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | float):
        x = float(v) * scale
        return f"{x:.{digits}g}"
    return str(v)


def _heat_cells(rows: Sequence[Mapping[str, Any]], gammas: list[float], lams: list[float]
                ) -> dict[str, np.ndarray]:
    shape = (len(gammas), len(lams))
    cells = {k: np.full(shape, np.nan) for k in ("rms", "settle", "force", "diverged", "n")}
    for i, g in enumerate(gammas):
        for j, lam in enumerate(lams):
            sel = [r for r in rows if r[GAMMA] == g and r[LAM] == lam]
            if not sel:
                continue
            ok = _ok(sel)
            cells["n"][i, j] = len(sel)
            cells["diverged"][i, j] = sum(r["status"] != "ok" for r in sel) / len(sel)
            for key, metric, scale in (("rms", "leg_rms_error_last_5s_m", 1e3),
                                       ("settle", "tracking_settling_time_s", 1.0)):
                v = _column(ok, metric)
                if np.isfinite(v).any():
                    cells[key][i, j] = scale * float(np.nanmedian(v))
            f = _column(sel, "peak_leg_force_n")
            if np.isfinite(f).any():
                cells["force"][i, j] = float(np.nanmax(f))
    return cells


def _plot_heatmaps(groups: Mapping[str, Sequence[Mapping[str, Any]]], gammas: list[float],
                   lams: list[float], path: Path) -> None:
    from ..plots import new_figure, save_figure

    panels = (("rms", "median last-5 s RMS error [mm]", "viridis"),
              ("settle", "median settling time (≤ 2 mm) [s]", "magma"),
              ("force", "max peak leg force [N]", "cividis"),
              ("diverged", "fraction diverged", "Reds"))
    fig = new_figure(16.0, 3.8 * len(groups) + 0.6)
    axes = np.atleast_2d(fig.subplots(len(groups), 4, squeeze=False))
    for row, (name, rows) in enumerate(groups.items()):
        cells = _heat_cells(rows, gammas, lams)
        for col, (key, title, cmap) in enumerate(panels):
            ax = axes[row, col]
            data = cells[key]
            im = ax.imshow(data, origin="lower", aspect="auto", cmap=cmap,
                           vmin=0.0 if key == "diverged" else None,
                           vmax=1.0 if key == "diverged" else None)
            for i in range(len(gammas)):
                for j in range(len(lams)):
                    v = data[i, j]
                    ax.text(j, i, "—" if not np.isfinite(v) else f"{v:.2g}", ha="center",
                            va="center", fontsize=6, color="w")
            ax.set_xticks(range(len(lams)), [f"{v:g}" for v in lams], fontsize=7)
            ax.set_yticks(range(len(gammas)), [f"{v:g}" for v in gammas], fontsize=7)
            ax.set_xlabel("λ [1/s]")
            ax.set_ylabel("γ [(N/mm)/(mm²·s)]")
            ax.set_title(f"{name}: {title}", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    save_figure(fig, path)


def _distribution_factors(study: Study) -> list[Any]:
    """The factors with a distribution panel (γ and λ have the heatmaps)."""
    return [f for f in study.factors if f.key not in (GAMMA, LAM)
            and (not f.is_grid or len(f.levels) > 1)]


def _plot_distributions(rows: Sequence[Mapping[str, Any]], study: Study, path: Path) -> None:
    from ..plots import new_figure, save_figure

    factors = _distribution_factors(study)
    metrics = METRICS[:3]
    fig = new_figure(4.2 * len(metrics), 3.0 * len(factors) + 0.5)
    axes = np.atleast_2d(fig.subplots(len(factors), len(metrics), squeeze=False))
    ok = _ok(rows)
    for i, f in enumerate(factors):
        for j, (metric, label, scale) in enumerate(metrics):
            ax = axes[i, j]
            if f.is_grid:
                data = [scale * _column([r for r in ok if r[f.key] == lv], metric)
                        for lv in f.levels]
                data = [d[np.isfinite(d)] for d in data]
                ax.boxplot([d if d.size else np.array([np.nan]) for d in data])
                ax.set_xticks(range(1, len(f.levels) + 1), [str(v) for v in f.levels],
                              fontsize=7)
            else:
                ax.plot(_column(ok, f.key), scale * _column(ok, metric), ".", ms=3)
            ax.set_xlabel(f.key, fontsize=8)
            ax.set_ylabel(label, fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def _markdown(study: Study, rows: Sequence[Mapping[str, Any]], meta: Mapping[str, Any],
              heat: bool, dist: bool, folder: Path) -> str:
    total = study.n_runs if meta.get("limit") is None else min(int(meta["limit"]), study.n_runs)
    status = {s: sum(r["status"] == s for r in rows) for s in ("ok", "diverged", "error",
                                                               "failed")}
    s = study.settings
    lines = [f"# Sweep report: {study.name}", "",
             f"Generated by `stewart sweep report` from the sweep folder `{folder.name}` "
             f"(study sha256 `{study.sha256[:12]}…`, stewart {meta.get('stewart_version')}).",
             "", f"{len(rows)} of {total} runs have a row: {status['ok']} ok, "
             f"{status['diverged']} diverged, {status['error']} refused before motion or "
             f"errored, {status['failed']} failed (their worker died twice).", "",
             f"Each run: {s['study.duration_s']:g} s at {s['study.rate_hz']:g} Hz on the "
             f"{s['plant.kind']} plant, the paper's reference ×{s['reference.amplitude_scale']:g}"
             f" in amplitude, ×{s['reference.frequency_scale']:g} in frequency; "
             + ("supervised." if s["study.supervise"] else "unsupervised."),
             "", "Factors: " + ", ".join(
                 f"`{f.key}` ({len(f.levels)} levels)" if f.is_grid else
                 f"`{f.key}` ({f.distribution} {dict(f.params)})" for f in study.factors)
             + (f"; {study.n_samples} Monte-Carlo samples ({s['study.sampler']})."
                if study.mc_factors else "."), ""]
    groups = _groups(rows, study)
    lines += ["## Per controller", "",
              "| controller | runs | diverged / errored / failed | stable | "
              "worst last-5 s RMS [mm] (run) | median last-5 s RMS [mm] | max peak force [N] |",
              "|---|---|---|---|---|---|---|"]
    for name, g in groups.items():
        ok = _ok(g)
        e = _column(ok, "leg_rms_error_last_5s_m")
        bad = len(g) - len(ok)
        worst = (f"{1e3 * float(np.nanmax(e)):.3g} (run {ok[int(np.nanargmax(e))]['run_index']})"
                 if np.isfinite(e).any() else "—")
        f = _column(g, "peak_leg_force_n")
        median = float(np.nanmedian(e)) if np.isfinite(e).any() else None
        peak = float(np.nanmax(f)) if np.isfinite(f).any() else None
        lines.append(f"| {name} | {len(g)} | {bad} | {100 * len(ok) / max(len(g), 1):.1f} % | "
                     f"{worst} | {_fmt(median, 1e3)} | {_fmt(peak)} |")
    lines.append("")
    if heat:
        lines += _stable_region(groups, study)
        lines += ["![γ×λ heatmaps](heatmaps.png)", ""]
    if dist:
        lines += ["## Distributions per factor level", "", "![distributions](distributions.png)",
                  ""]
    lines += _ranking_lines(groups, study)
    lines += _worst_lines(rows, study, folder)
    return "\n".join(lines) + "\n"


def _levels(study: Study, key: str) -> list[Any]:
    return next(list(f.levels) for f in study.factors if f.key == key)


def _stable_region(groups: Mapping[str, Sequence[Mapping[str, Any]]], study: Study) -> list[str]:
    gammas, lams = _levels(study, GAMMA), _levels(study, LAM)
    lines = ["## Stable region (γ × λ)", "",
             "A cell is stable when none of its runs diverged (plant divergence, non-finite "
             "state, a gain past the law's bound or > 1 % saturated ticks).", ""]
    for name, g in groups.items():
        cells = _heat_cells(g, gammas, lams)
        lines += [f"**{name}** — stable cells marked ✓ (rows γ, columns λ [1/s]):", "",
                  "| γ \\ λ | " + " | ".join(f"{v:g}" for v in lams) + " |",
                  "|---" * (len(lams) + 1) + "|"]
        for i, gm in enumerate(gammas):
            marks = []
            for j in range(len(lams)):
                d = cells["diverged"][i, j]
                marks.append("·" if not np.isfinite(d) else "✓" if d == 0 else
                             f"✗ {100 * d:.0f} %")
            lines.append(f"| {gm:g} | " + " | ".join(marks) + " |")
        stable = [(gammas[i], lams[j]) for i in range(len(gammas)) for j in range(len(lams))
                  if cells["diverged"][i, j] == 0]
        lines += ["", f"{len(stable)} of {len(gammas) * len(lams)} cells stable"
                  + (f"; γ ∈ [{min(p[0] for p in stable):g}, {max(p[0] for p in stable):g}], "
                     f"λ ∈ [{min(p[1] for p in stable):g}, {max(p[1] for p in stable):g}] "
                     "span them." if stable else "."), ""]
    return lines


def _ranked(rows: Sequence[Mapping[str, Any]], mc: list[str], grid: list[str], metric: str
            ) -> tuple[list[tuple[str, float, float | None]], float | None]:
    ranked: list[tuple[str, float, float | None]] = []
    r2 = None
    if mc:
        src, r2 = sensitivity_ranking(rows, mc, metric)
        ranked += [(f, v, rho) for f, v, rho in src]
    ranked += [(f, v, None) for f, v in main_effects(rows, grid, metric)]
    ranked.sort(key=lambda t: -t[1])
    return ranked, r2


def _ranking_lines(groups: Mapping[str, Sequence[Mapping[str, Any]]], study: Study) -> list[str]:
    mc = [f.key for f in study.mc_factors]
    grid = [f.key for f in study.grid_factors if f.key != KIND and len(f.levels) > 1]
    if not mc and not grid:
        return []
    lines = ["## First-order sensitivity", ""]
    if mc:
        lines += ["Monte-Carlo factors: squared standardized regression coefficients (SRC², a "
                  "first-order index when R² is near 1) and Spearman's ρ.", ""]
    if grid:
        lines += ["Grid factors: first-order (main-effect) index Var(E[Y | level]) / Var(Y) "
                  "over the full factorial.", ""]
    lines += ["The last-5 s RMS error is ranked over the runs that did not diverge; "
              "divergence (0/1) over every run with a result.", ""]
    for name, g in groups.items():
        ok = _ok(g)
        done = [r for r in g if r.get("diverged") is not None]
        for title, rows, metric in (("last-5 s RMS error", ok, "leg_rms_error_last_5s_m"),
                                    ("divergence", done, "diverged")):
            ranked, r2 = _ranked(rows, mc, grid, metric)
            if not ranked:
                continue
            lines += [f"**{name}: {title}** ({len(rows)} runs):", "",
                      "| rank | factor | index | Spearman ρ |", "|---|---|---|---|"]
            for k, (f, v, rho) in enumerate(ranked, 1):
                lines.append(f"| {k} | `{f}` | {v:.3f} | {_fmt(rho, digits=2)} |")
            if r2 is not None:
                lines += ["", f"R² of the linear fit on the Monte-Carlo factors: {r2:.3f}."]
            lines += ["", f"The factor that drives the {title} most: `{ranked[0][0]}`.", ""]
    return lines


def _worst_lines(rows: Sequence[Mapping[str, Any]], study: Study, folder: Path) -> list[str]:
    worst = worst_runs(rows)
    keys = [f.key for f in study.factors]
    lines = ["## The 10 worst runs", "",
             f"Reproduce any of them with `stewart sweep rerun {folder} INDEX --out RUN`.", "",
             "| run | " + " | ".join(f"`{k}`" for k in keys)
             + " | status | last-5 s RMS [mm] | peak force [N] | settles [s] | why |",
             "|---" * (len(keys) + 6) + "|"]
    for r in worst:
        why = r.get("error") or r.get("diverged_reasons") or r.get("first_fault") or ""
        lines.append(f"| {r['run_index']} | " + " | ".join(_fmt(r.get(k), digits=4) for k in keys)
                     + f" | {r['status']} | {_fmt(r.get('leg_rms_error_last_5s_m'), 1e3)} | "
                     f"{_fmt(r.get('peak_leg_force_n'))} | "
                     f"{_fmt(r.get('tracking_settling_time_s'))} | {str(why)[:120]} |")
    return lines + [""]


def write_report(path: str | Path, *, markdown: str | Path | None = None) -> list[Path]:
    """Write the figures and ``report.md`` into the sweep folder ``path``; returns the files.

    ``markdown``: also write the report there (e.g. ``docs/sensitivity.md``),
    with its figures copied beside it as ``<stem>-<figure>.png``.
    """
    import shutil

    from ..runs import output_file

    folder = Path(path)
    store = SweepStore(folder)
    study = store.study(check_version=False)
    rows = read_rows(folder).to_pylist()
    written: list[Path] = []
    keys = {f.key for f in study.grid_factors}
    heat = GAMMA in keys and LAM in keys and bool(rows)
    if heat:
        with output_file(folder / "heatmaps.png", force=True) as tmp:
            _plot_heatmaps(_groups(rows, study), _levels(study, GAMMA), _levels(study, LAM),
                           tmp.with_suffix(".png"))
            tmp.with_suffix(".png").replace(tmp)
        written.append(folder / "heatmaps.png")
    dist = bool(rows) and bool(_distribution_factors(study))
    if dist:
        with output_file(folder / "distributions.png", force=True) as tmp:
            _plot_distributions(rows, study, tmp.with_suffix(".png"))
            tmp.with_suffix(".png").replace(tmp)
        written.append(folder / "distributions.png")
    text = _markdown(study, rows, store.meta(), heat, dist, folder)
    with output_file(folder / "report.md", force=True) as tmp:
        tmp.write_text(text, encoding="utf-8")
    written.append(folder / "report.md")
    if markdown is not None:
        target = Path(markdown)
        for fig in [p for p in written if p.suffix == ".png"]:
            copy = target.parent / f"{target.stem}-{fig.name}"
            with output_file(copy, force=True) as tmp:
                shutil.copyfile(fig, tmp)
            text = text.replace(f"({fig.name})", f"({copy.name})")
            written.append(copy)
        with output_file(target, force=True) as tmp:
            tmp.write_text(text, encoding="utf-8")
        written.append(target)
    return written
