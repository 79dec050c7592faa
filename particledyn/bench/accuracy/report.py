"""The work-precision study's output: the Markdown and console tables, the CSV, JSON and Markdown
files and one plot per problem."""

from __future__ import annotations

import json
import math
import os

import numpy as np

from ...errors import SceneError
from .sweeps import ORDERS, _label, _log

def _g(v, spec=".3g"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


def _time(entry, key):
    return f"{entry[key]:.3g} s" if key in entry else "not reached"


def summary_markdown(study) -> str:
    meta = study["meta"]
    lines = ["# particledyn work-precision study", "",
             f"Device: {meta['device']}; machine: {meta['machine']}; Warp {meta['warp']}, NumPy {meta['numpy']}, "
             + (f"SciPy {meta['scipy']}." if meta["peers"] else
                f"SciPy {meta['scipy']} (peers skipped: --no-peer)." if meta.get("no_peer") and meta["scipy"] else
                "SciPy not installed: peers skipped (`pip install 'particledyn[compare]'`).")
             + f"{' --quick.' if meta['quick'] else ''} "
             + ("Each problem under its own budget (below), one run a point; times are "
                if all(i.get("levels") for i in study["problems"].values()) else
                f"Runs capped at {meta['max_run_seconds']:g} s, median of up to {meta['repeats']} runs (those over a "
                "few seconds run once); times are ")
             + ("process CPU times (--clock cpu)." if meta["clock"] == "cpu_s" else "wall times."), "",
             "Error: RMS particle distance to the reference / the problem's length, at the final time. "
             "Times to reach a level are interpolated in log-log along each solver's curve (f64 / f32: "
             "particledyn in float64 / float32; (tol): the tolerance sweep, else fixed dt; SciPy in float64).", ""]
    for name, info in study["problems"].items():
        if info.get("levels"):
            lines += scale_markdown(study, name)
            continue
        lines += [f"## {info['title']}", ""]
        de = ", ".join(f"{p} {v * 1e6:.0f} us" for p, v in info["deriv_eval_s"].items())
        fd = ", ".join(f"{p} {v * 1e6:.0f} us" for p, v in info.get("derivative_s", {}).items())
        lines += [f"T = {info['duration']:g} s, {info['params'].get('particles')} particles. Reference: "
                  f"{info['reference']}" + ("" if not info["reference_checks"] else
                                            " (its own error: " + ", ".join(
                                                f"{k} {_g(v, '.2g')}" if isinstance(v, float) else f"{k} {v}"
                                                for k, v in info["reference_checks"].items()) + ")")
                  + f". One deriv_eval (the reference path): {de}"
                  + (f"; one system.derivative (the fused one the solvers use): {fd}" if fd else "")
                  + f"; the NumPy right-hand side: {info['numpy_rhs_s'] * 1e6:.0f} us.", "",
                  f"![work-precision: {name}](accuracy_{name}.png)", "",
                  "| error | fastest | time | particledyn's fastest | time | SciPy's fastest | time | "
                  "ours (f64) / SciPy DOP853 |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for e in [s for s in study["summary"] if s["problem"] == name]:
            lines.append(f"| {e['level']:.0e} | {e.get('fastest', '-')} | {_time(e, 'fastest_s')} | "
                         f"{e.get('ours', '-')} | {_time(e, 'ours_s')} | {e.get('scipy', '-')} | "
                         f"{_time(e, 'scipy_s')} | {_g(e.get('ratio_ours_f64_to_scipy_dop853'), '.2f')} |")
        ratios = [e["ratio_ours_f64_to_scipy_dop853"] for e in study["summary"]
                  if e["problem"] == name and "ratio_ours_f64_to_scipy_dop853" in e]
        if ratios:
            lines.append(f"\nparticledyn (float64) takes <= 1/5 of SciPy DOP853's time at "
                         f"{sum(r <= 0.2 for r in ratios)} of {len(ratios)} levels (the target is all of them).")
        floor = info["reference_floor"]
        if floor:
            lines.append(f"\nLevels below 10x the reference's own error ({floor:.1g}) are not claimed.")
        needs = [e for e in study["summary"] if e["problem"] == name and "scipy_dop853_s" in e]
        if needs:
            lines += ["", "Cost per right-hand-side evaluation (time / evaluations, the solver's own kernels "
                      "included): now, and what would give 1/5 of SciPy DOP853's time at the same number of "
                      "evaluations:", "",
                      "| error | SciPy DOP853 | particledyn's fastest (f64) | per evaluation now | needed | "
                      "particledyn DOP853 per evaluation now | needed |", "| --- | --- | --- | --- | --- | --- | --- |"]

            def us(e, key):
                return f"{e[key] * 1e6:.0f} us" if key in e else "-"
            for e in needs:
                lines.append(f"| {e['level']:.0e} | {e['scipy_dop853_s']:.3g} s | {e.get('ours_f64', '-')} | "
                             f"{us(e, 'ours_f64_s_per_eval')} | {us(e, 'ours_f64_needed_s_per_eval')} | "
                             f"{us(e, 'dop853_s_per_eval')} | {us(e, 'dop853_needed_s_per_eval')} |")
        lines += ["", "Fitted orders: the slope of log error against log dt at fixed dt (RK45 and DOP853 with "
                  "adaptive=False), over the 3 smallest dt whose error lies between 100x the floor (the "
                  "reference's error, or eps) and 0.1:", "",
                  "| solver | theory | float64 | float32 |", "| --- | --- | --- | --- |"]
        for solver in ORDERS:
            o = {x["precision"]: x for x in study["orders"] if x["problem"] == name and x["solver"] == solver}
            if not o:
                continue

            def fmt(x):
                if x is None:
                    return "-"
                if x["order"] is None:
                    return f"n/a ({x['points']} point{'s' * (x['points'] != 1)} in range)"
                return f"{x['order']:.2f} ({x['points']} pts)"
            lines.append(f"| {solver} | {ORDERS[solver]} | {fmt(o.get('float64'))} | {fmt(o.get('float32'))} |")
        bad = [r for r in study["runs"] if r["problem"] == name and r["status"] != "ok"]
        if bad:
            lines += ["", "Runs that did not finish (listed, not dropped):", ""]
            for r in bad:
                what = f"dt {r['dt']:.3g}" if r["mode"] == "fixed dt" else f"rtol {r['rtol']:.0e}"
                lines.append(f"- {_label(r)}, {what}: {r['status']}")
        lines.append("")
    return "\n".join(lines)


def scale_markdown(study, name) -> list[str]:
    """The Markdown of one problem studied at scale (:mod:`.scale`): the reference and its own error,
    which solver reaches each error level first (at the end and over time), every run, what was
    skipped and why."""
    info = study["problems"][name]
    ref = info["reference_detail"]
    clock = study["meta"]["clock"]
    span = ref["checked_span_s"]
    whole = span >= info["duration"] * (1 - 1e-9)
    curve = ", ".join(f"{v:.2g}" for v in ref["check_curve"])
    de = ", ".join(f"{p} {v * 1e6:.0f} us" for p, v in info["deriv_eval_s"].items())
    lines = [f"## {info['title']}", "",
             f"{info['params'].get('particles')} particles, omega_max {info['params'].get('omega_max', math.nan):.4g} "
             f"rad/s; T = {info['duration']:g} s, {info['saves']} saves; budget {info['budget_s']:g} s of wall time "
             f"(reference included), each run capped at {info['max_run_seconds']:g} s; sweeps in "
             f"{', '.join(info['precisions'])}; the study took {info['study_wall_s']:.0f} s."
             + (f" One deriv_eval: {de}." if de else ""), "",
             f"**Reference:** {info['reference']} ({ref['steps']} steps, {ref['run_s']:.1f} s). Its own error, "
             f"estimated by running it again at half its step "
             + ("over the whole span" if whole else f"over the first {span:g} s only (the whole span did not fit "
                "the budget: the estimate covers those saves, not the end)")
             + f" ({ref['check_s']:.1f} s), the difference times 2^p / (2^p - 1): **{info['reference_floor']:.2g}** "
             f"(at the saves checked: {curve}).", ""]
    if not ref["steps"]:
        lines[-2] = f"**Reference:** {info['reference']}: nothing was run."
        return lines
    for p, twin in ref.get("twin_curves", {}).items():
        lines += [f"**The {p} twin** (the reference's method and step in {p}: only the arithmetic differs, "
                  f"{ref['twin_s'][p]:.1f} s) ends **{twin[-1]:.2g}** from the reference (at the saves: "
                  + ", ".join(f"{v:.2g}" for v in twin) + f"): {p} rounding, amplified by the cloth's unstable "
                  "motion, alone puts a run that far off; it bounds what a run in that precision can be told "
                  "apart from, not the method.", ""]
    if ref.get("claims"):
        level = ref.get("horizon_level", 1e-3)
        lines += ["**Claims:** nothing below 10x the larger of the reference's error and the twin's distance, at "
                  "each save (runs below are marked at the floor); at the end that is "
                  + ", ".join((f"{c['error']:.2g}" if math.isfinite(c["error"]) else "nothing (the reference's "
                               "error there is not checked)") + f" ({p})" for p, c in ref["claims"].items())
                  + f". The horizon, the last save up to which {level:g} can be claimed at every save: "
                  f"**t = {ref['mid_time_s']:g} s**" + ("" if ref["claims"] and all(
                      c["curve"][ref["mid_index"]] <= level for c in ref["claims"].values())
                      else f" (the first save: {level:g} is not claimable at any save)") + ".", ""]
    if ref.get("skipped"):
        lines += ["More accurate references not run: " + "; ".join(ref["skipped"]) + ".", ""]
    lines += [f"![work-precision: {name}](accuracy_{name}.png)", "",
              "Which solver reaches each error level first (time interpolated in log-log along its curve; "
              "'<=' where its cheapest run is already below the level):", "",
              f"| error level | first at the end | time | first over time (RMS over the saves) | time | "
              f"first at t = {ref.get('mid_time_s', 0):g} s{' (the horizon)' if ref.get('claims') else ''} | time | "
              "the fastest five at the end |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    by = {(e["metric"], e["level"]): e for e in study["summary"] if e["problem"] == name}
    for level in info["levels"]:
        end, over, mid = by.get(("error", level)), by.get(("rms_error", level)), by.get(("mid_error", level))
        if end is None and over is None and mid is None:
            continue

        def cell(e):
            if e is None or e["first"] is None:
                return "not reached | -"
            return f"{e['first']} | {'<= ' if e['bounded'] else ''}{e['time']:.3g} s"
        others = ", ".join(f"{k} {v:.3g} s" for k, v in list((end or {}).get("all", {}).items())[:5])
        lines.append(f"| {level:.0e} | {cell(end)} | {cell(over)} | {cell(mid)} | {others or '-'} |")
    floor = info["reference_floor"]
    claim = ref.get("claim_floor")
    if claim:
        listed = (f"Levels below the claims' floors (at the end {_g(claim['error'], '.1g')}, over time "
                  f"{_g(claim['rms_error'], '.1g')}, at t = {ref['mid_time_s']:g} s {_g(claim['mid_error'], '.1g')}"
                  + ("; '-': the reference's error not checked there" if not all(
                      v is not None and math.isfinite(v) for v in claim.values()) else "") + ") are not listed")
    else:
        listed = (f"Levels below 10x the reference's error ({floor:.1g}; at t = {ref.get('mid_time_s', 0):g} s: "
                  f"{ref.get('mid_floor', floor):.1g}) are not listed")
    lines += ["", listed + " (a '-' where only one of the columns claims it).", "",
              "Every run (" + ("wall" if clock == "wall_s" else "CPU") + " time with the set-up, compile apart; "
              "CG iterations a step for the implicit ones):", "",
              "| solver | dt [s] | steps | time [s] | set-up [s] | compile [s] | final error | RMS error over time | "
              f"error at t = {ref.get('mid_time_s', 0):g} s | CG it/step | status |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    rows = [r for r in study["runs"] if r["problem"] == name]
    order = {k: i for i, k in enumerate(dict.fromkeys(_label(r) for r in rows))}
    for r in sorted(rows, key=lambda r: (order[_label(r)], -(r["dt"] or 0.0))):
        its = (r["cg_iterations"] / r["steps"]) if r.get("cg_iterations") and r.get("steps") else None
        mark, rms_mark, mid_mark = (" (at floor)" if r.get(k) else "" for k in ("at_floor", "rms_at_floor",
                                                                                   "mid_at_floor"))
        lines.append(f"| {_label(r)} | {_g(r['dt'])} | {_g(r['steps'], 'd') if r['steps'] else '-'} | "
                     f"{_g(r[clock])} | {_g(r.get('setup_s'), '.2g')} | {_g(r.get('compile_s'), '.2g')} | "
                     f"{_g(r['error'], '.2e')}{mark} | {_g(r['rms_error'], '.2e')}{rms_mark} | "
                     f"{_g(r.get('mid_error'), '.2e')}{mid_mark} | "
                     f"{_g(its, '.1f')} | "
                     f"{r['status'] or '-'} |")
    lines.append("")
    return lines


def print_summary(study) -> None:
    print(summary_markdown(study))


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def output_files(problem_names) -> list[str]:
    """The files ``write_outputs`` writes under --out."""
    return ["accuracy.csv", "accuracy.json", "accuracy.md"] + [f"accuracy_{n}.png" for n in problem_names]


def earlier_outputs(out_dir: str, written) -> list[str]:
    """The files under ``out_dir`` that an accuracy study names (``output_files`` of any problem:
    accuracy.csv, .json, .md, accuracy_<problem>.png) but that are not in ``written``: an earlier
    study's, which ``bench accuracy --force`` removes so that none is taken for this study's."""
    from ..problems import check_problem_name

    kept = {os.path.abspath(path) for path in written}
    found = []
    for name in sorted(os.listdir(out_dir)):
        stem = name[len("accuracy_"):-len(".png")] if name.startswith("accuracy_") and name.endswith(".png") else None
        if name not in output_files([]) and stem is None:
            continue
        if stem is not None:
            try:
                check_problem_name(stem)
            except SceneError:
                continue  # (not a name the study writes)
        path = os.path.join(out_dir, name)
        if os.path.abspath(path) not in kept and os.path.isfile(path):
            found.append(path)
    return found


def write_outputs(study, out_dir: str, log=_log) -> list[str]:
    """Writes accuracy.csv (one row per run), accuracy.json (everything), accuracy.md (the tables)
    and one accuracy_<problem>.png per problem (if matplotlib is installed); returns the paths."""
    import csv

    written = []
    path = os.path.join(out_dir, "accuracy.csv")
    keys = list(dict.fromkeys(k for r in study["runs"] for k in r if k != "save_errors"))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(study["runs"])
    written.append(path)
    path = os.path.join(out_dir, "accuracy.json")
    with open(path, "w") as f:
        json.dump(_jsonable(study), f, indent=1, allow_nan=False)
    written.append(path)
    path = os.path.join(out_dir, "accuracy.md")
    with open(path, "w") as f:
        f.write(summary_markdown(study))
    written.append(path)
    try:
        import matplotlib
    except ImportError:
        log("plots skipped: matplotlib is not installed (pip install 'particledyn[plot]')")
        return written
    matplotlib.use("Agg")
    for name, info in study["problems"].items():
        path = os.path.join(out_dir, f"accuracy_{name}.png")
        (plot_scale if info.get("levels") else plot_problem)(study, name, path)
        written.append(path)
    return written


_STYLE = {  # label stem -> (colour, marker): one distinct pair per solver and peer
    "euler": ("#1f77b4", "o"), "midpoint": ("#ff7f0e", "s"), "rk4": ("#2ca02c", "^"),
    "symplectic-euler": ("#d62728", "v"), "verlet": ("#9467bd", "D"), "implicit-euler": ("#8c564b", "P"),
    "rk45": ("#e377c2", "X"), "dop853": ("#17becf", "*"), "rk45 (tol)": ("#bcbd22", "h"),
    "dop853 (tol)": ("navy", "p"), "scipy RK45": ("#7f7f7f", "<"), "scipy DOP853": ("black", ">"),
    "scipy Radau": ("#a05000", "1"), "scipy BDF": ("0.314", "2"),
    "implicit-euler:jacobi": ("#8c564b", "P"), "implicit-euler:multigrid": ("#ff9896", "d"), "bdf2": ("darkgreen", "8"),
    "bdf2:jacobi": ("darkgreen", "8"), "bdf2:multigrid": ("limegreen", "H"),
}


def plot_problem(study, name, path) -> None:
    """log error against log wall time (top) and log evaluations (bottom), float64 with SciPy (left)
    and float32 (right); one line per solver and peer."""
    import matplotlib.pyplot as plt

    info = study["problems"][name]
    rows = [r for r in study["runs"] if r["problem"] == name and r["status"] == "ok" and r["error"] > 0]
    fig, axes = plt.subplots(2, 2, figsize=(13, 10), sharey=True)
    for col, precision in enumerate(("float64", "float32")):
        for label in dict.fromkeys(_label(r) for r in rows):
            sel = [r for r in rows if _label(r) == label and r["precision"] == precision]  # SciPy: float64
            if not sel:
                continue
            stem = label.replace(" f64", "").replace(" f32", "")
            colour, marker = _STYLE.get(stem, ("0.2", "."))
            style = "--" if stem.startswith("scipy") else "-"
            for row_i, key in enumerate((study["meta"]["clock"], "evals")):
                pts = sorted((r[key], r["error"]) for r in sel)
                axes[row_i, col].loglog(*zip(*pts), style, color=colour, marker=marker, label=stem, markersize=6)
        clock = "CPU time [s]" if study["meta"]["clock"] == "cpu_s" else "wall time [s]"
        for row_i, xlabel in enumerate((clock, "right-hand-side evaluations")):
            ax = axes[row_i, col]
            ax.set_xlabel(xlabel)
            ax.grid(True, which="both", alpha=0.3)
            if info["reference_floor"]:
                ax.axhline(10 * info["reference_floor"], color="grey", lw=0.8, ls=":")
            ax.set_title(f"{precision}" + (" (SciPy dashed)" if precision == "float64" else ""))
        if axes[0, col].get_legend_handles_labels()[0]:  # (a precision not run: an empty panel, no legend)
            axes[0, col].legend(fontsize=8, ncol=2, loc="lower left")
    for row_i in range(2):
        axes[row_i, 0].set_ylabel("final RMS position error / length")
    fig.suptitle(f"{info['title']} on {study['meta']['device']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scale(study, name, path) -> None:
    """A problem at scale: the final error (left) and the RMS error over time (right) against time,
    one line per solver, the reference's error (x10) dotted."""
    import matplotlib.pyplot as plt

    info = study["problems"][name]
    clock = study["meta"]["clock"]
    rows = [r for r in study["runs"] if r["problem"] == name and r["status"] == "ok" and r["error"] > 0]
    fig, axes = plt.subplots(1, 3, figsize=(19, 5.8), sharey=True)
    for col, (key, title) in enumerate((("error", "at the end"), ("rms_error", "over time (RMS over the saves)"))):
        ax = axes[col]
        for label in dict.fromkeys(_label(r) for r in rows):
            sel = sorted((r[clock], r[key]) for r in rows if _label(r) == label)
            stem = label.replace(" f64", "").replace(" f32", "")
            colour, marker = _STYLE.get(stem, ("0.2", "."))
            ax.loglog(*zip(*sel), "-", color=colour, marker=marker, label=label, markersize=6)
        claim = info["reference_detail"].get("claim_floor")
        if claim and math.isfinite(claim[key]):
            ax.axhline(claim[key], color="grey", lw=0.8, ls=":", label="the claims' floor (reference, twin)")
        elif not claim and info["reference_floor"]:
            ax.axhline(10 * info["reference_floor"], color="grey", lw=0.8, ls=":", label="10x the reference's error")
        ax.set_xlabel("CPU time [s]" if clock == "cpu_s" else "wall time [s] (set-up included, compile excluded)")
        ax.set_title(f"error {title}")
        ax.grid(True, which="both", alpha=0.3)
    ax = axes[2]  # the error against simulated time: each solver's finest run, the reference's own
    times = info["duration"] * np.arange(1, info["saves"] + 1) / info["saves"]
    for label in dict.fromkeys(_label(r) for r in rows):
        finest = min((r for r in rows if _label(r) == label and r.get("save_errors")), key=lambda r: r["dt"],
                     default=None)
        if finest is not None:
            stem = label.replace(" f64", "").replace(" f32", "")
            colour, marker = _STYLE.get(stem, ("0.2", "."))
            ax.semilogy(times, finest["save_errors"], "-", color=colour, marker=marker, markersize=4,
                        label=f"{label} dt {finest['dt']:.2g} s")
    check = info["reference_detail"]["check_curve"]
    ax.semilogy(times[:len(check)], check, "k--", lw=1.5, label="the reference's own error (step halving)")
    for p, twin in info["reference_detail"].get("twin_curves", {}).items():
        ax.semilogy(times, twin, "k:", lw=1.5, label=f"the {p} twin (rounding through the motion)")
    horizon = info["reference_detail"].get("mid_time_s")
    if info["reference_detail"].get("claims") and horizon:
        ax.axvline(horizon, color="grey", lw=0.8, ls="-.", label=f"the horizon t = {horizon:g} s")
    ax.set_xlabel("simulated time [s]")
    ax.set_title("error over time: each solver's finest run")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    axes[0].set_ylabel("RMS position error / cloth size")
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(f"{info['title']} on {study['meta']['device']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
