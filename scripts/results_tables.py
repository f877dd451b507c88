#!/usr/bin/env python3
"""Rewrites the tables of docs/results.md and docs/online.md from the examples' summary.json.

Each table sits between two marker comments,

    <!-- results:NAME -->
    Machine: ...
    | ... generated ... |
    <!-- /results:NAME -->

and is rebuilt from the summary.json that one example run wrote with --out DIR (the blocks
below name the run and its folder; the docs give the command beside each table). The first
line of a block, "Machine: ...", names the machine the run was measured on: --machine sets it,
otherwise the line already in the doc is kept.

    scripts/results_tables.py                       # rewrite every block whose summary exists
    scripts/results_tables.py --check               # exit 1 if a doc differs from the summaries
    scripts/results_tables.py --only vanderpol,pendulum --machine "2-core x86-64 VM, AVX-512"
    scripts/results_tables.py --summary qarm=/tmp/qarm/summary.json

Exit status: 0 in sync (or rewritten), 1 a doc differs (--check), 2 a summary is missing or
unreadable, or a marker is missing from a doc. Python 3 standard library only.
"""

import argparse
import json
import math
import os
import sys

MINUS = "\u2212"

# ---------------------------------------------------------------------------------------------
# Formatting: the conventions of examples/common/report.cpp (times) and of the docs' tables.


def is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def ms(seconds):
    """Milliseconds at three significant digits, as the programs print them."""
    if not is_number(seconds):
        return "–"
    v = 1e3 * seconds
    digits = 4 if v < 0.1 else 3 if v < 1 else 2 if v < 10 else 1 if v < 100 else 0
    return f"{v:.{digits}f}"


def us(seconds):
    if not is_number(seconds):
        return "–"
    return sig(1e6 * seconds, 2) + " µs"


def sig(v, n):
    """v with n significant digits, never in exponent form."""
    if not is_number(v):
        return "–"
    if v == 0:
        return "0"
    digits = max(0, n - 1 - int(math.floor(math.log10(abs(v)))))
    text = f"{v:.{digits}f}"
    # Rounding may have carried into one more digit (9.996 -> 10.00): drop the extra one.
    if digits > 0 and len(text.replace("-", "").replace(".", "").lstrip("0")) > n:
        text = f"{v:.{digits - 1}f}"
    return text.replace("-", MINUS)


def percent(rel, digits=2):
    if not is_number(rel):
        return "—"
    v = 100 * rel
    text = f"{abs(v):.{digits}f} %"
    return (MINUS if v < 0 or (v == 0 and math.copysign(1, v) < 0) else "+") + text


def iterations(run, suffix=""):
    m, s = run.get("iterations_mean"), run.get("iterations_std")
    if not is_number(m):
        return "–"
    if is_number(s) and s > 0:
        return f"{m:.2f} ± {s:.2f}{suffix}"
    return f"{m:.2f}{suffix}" if m != round(m) else f"{int(round(m))}{suffix}"


def cycle(run):
    return " / ".join(
        ms(run.get(k)) for k in ("time_per_input_mean_s", "time_per_input_p99_s", "time_per_input_max_s")
    )


def is_nmpc(run):
    return run["name"].startswith("NL-")


def qp_sim(run):
    if is_nmpc(run):
        return "—"
    return f"{ms(run.get('qp_time_mean_s'))} / {ms(run.get('simulation_time_mean_s'))}"


def count(run, key):
    return f"{int(run.get(key, 0))} / {int(run['steps'])}"


def ratio(slow, fast):
    a, b = slow.get("time_per_input_mean_s"), fast.get("time_per_input_mean_s")
    if not (is_number(a) and is_number(b)) or b <= 0:
        return math.nan
    return a / b


def times(r):
    return f"{r:.1f}×" if is_number(r) else "–"


def verdict(ok):
    return "**met**" if ok else "not met"


def table(head, rows):
    def line(cells):
        return "|" + "|".join(f" {c} " if c else " " for c in cells) + "|"
    return [line(head), "|" + "---|" * len(head)] + [line(r) for r in rows]


def find(summary, name):
    for run in summary["controllers"]:
        if run["name"] == name:
            return run
    raise KeyError(f"{summary.get('example', '?')}: no controller '{name}' in summary.json")


# ---------------------------------------------------------------------------------------------
# Van der Pol (the paper's §5.2) and the pendulum.

VANDERPOL_PAPER = [  # §5.2 of the paper: LPV-EM and NL-EM (MATLAB, CasADi/Ipopt)
    ["paper: LPV-EM", "0.68", "within 0.3 %", "4 ± 1", "115", ""],
    ["paper: NL-EM", "0.68", "—", "", "1120", ""],
]


def vanderpol(s, _all):
    head = ["controller", "max ‖r − x‖∞", "vs " + s["baseline"], "iterations",
            "ms per input (mean / p99 / max)", "QP / sim ms per input"]
    rows = []
    for r in s["controllers"]:
        rows.append([r["name"], sig(r["tracking_error_max"], 4),
                     "—" if r["name"] == s["baseline"] else percent(r.get("tracking_error_relative_to_baseline")),
                     iterations(r), cycle(r), qp_sim(r)])
    return table(head, rows + VANDERPOL_PAPER)


def vanderpol_targets(s, _all):
    lpv, nl = find(s, "LPV-EM"), find(s, "NL-EM")
    rel = lpv["tracking_error_relative_to_baseline"]
    t = lpv["time_per_input_mean_s"]
    speed = ratio(nl, lpv)
    rows = [
        ["LPV-EM's max tracking error within 1 % of NL-EM's", percent(rel, 3), verdict(abs(rel) <= 0.01)],
        ["LPV-EM's iterations about 4 ± 1 or fewer (mean ≤ 5)", iterations(lpv), verdict(lpv["iterations_mean"] <= 5)],
        ["LPV-EM ≤ 1 ms per input (mean)", ms(t) + " ms", verdict(t <= 1e-3)],
        ["LPV-EM ≥ 100× faster than NL-EM per input, same run", times(speed), verdict(speed >= 100)],
        ["hardware limit: LPV-EM ≤ 0.2 ms per input", ms(t) + " ms", verdict(t <= 0.2e-3)],
        ["hardware limit: LPV-EM ≥ 300× faster than NL-EM", times(speed), verdict(speed >= 300)],
    ]
    return table(["target", "this run", ""], rows)


def pendulum(s, _all):
    head = ["controller", "max \\|r − θ\\|", "vs " + s["baseline"], "iterations",
            "ms per input (mean / p99 / max)", "fallbacks", "not converged"]
    rows = [[r["name"], sig(r["tracking_error_max"], 4),
             "—" if r["name"] == s["baseline"] else percent(r.get("tracking_error_relative_to_baseline")),
             iterations(r), cycle(r), count(r, "controller_failures"), count(r, "not_converged_steps")]
            for r in s["controllers"]]
    lines = table(head, rows)
    lpv, nl = find(s, "LPV-EM"), find(s, "NL-EM")
    lines += ["", f"NL-EM's time per input over LPV-EM's: {times(ratio(nl, lpv))}."]
    return lines


# ---------------------------------------------------------------------------------------------
# QArm (the paper's §5.1, Table 1).

QARM_ORDER = ["LTI-Oracle", "LTI", "NL-Taylor", "LPV-EM", "LPV-EM-acc", "LPV-EM-RTI"]
# Table 1 of the paper, per controller: tracking error, offline s, iterations, cycle ms (the
# values of examples/qarm/qarm_report.cpp).
QARM_PAPER = {
    "LTI-Oracle": ("0.0033", "3", None, "40"),
    "LTI": ("0.323", "3", None, "40"),
    "NL-Taylor": ("0.0931", "245", "1 NLP", "5100"),
    "LPV-EM": ("0.0226", "3", "11", "8680"),
    "LPV-EM-acc": ("0.0226", "3", "6", "4290"),
    "LPV-EM-RTI": ("–", None, None, None),
}


def qarm_runs(s):
    names = [n for n in QARM_ORDER if any(r["name"] == n for r in s["controllers"])]
    return [find(s, n) for n in names]


def paper(value, name, i):
    p = QARM_PAPER.get(name, (None,) * 4)[i]
    return f"{value} ({p})" if p is not None else value


def qarm_iterations(r):
    return iterations(r, " Ipopt" if is_nmpc(r) else "")


def qarm_table1(s, _all):
    runs = qarm_runs(s)
    head = [""] + [r["name"] for r in runs]

    def row(label, f):
        return [label] + [f(r) for r in runs]

    def offline(r):
        v = r.get("offline_time_s", 0)
        return "0" if not v else f"{v:.1f}"

    rows = [
        row("tracking error ‖r − Cx‖ℓ∞, k ≥ 20", lambda r: paper(sig(r["tracking_error_max"], 3), r["name"], 0)),
        row("offline model construction s", lambda r: paper(offline(r), r["name"], 1)),
        row("mean QP / simulation time per cycle ms", qp_sim),
        row("mean iterations per cycle", lambda r: paper(qarm_iterations(r), r["name"], 2)),
        row("mean / p99 / max control cycle ms", lambda r: paper(cycle(r), r["name"], 3)),
        row("steps that fell back", lambda r: count(r, "controller_failures")),
    ]
    return table(head, rows)


def qarm_table(s, _all):
    runs = qarm_runs(s)
    head = [""] + [r["name"] for r in runs]

    def row(label, f):
        return [label] + [f(r) for r in runs]

    rows = [
        row("tracking error ‖r − Cx‖ℓ∞, k ≥ 20", lambda r: sig(r["tracking_error_max"], 3)),
        row("mean iterations per cycle", qarm_iterations),
        row("mean / p99 / max control cycle ms", cycle),
        row("QP / simulation ms per cycle", qp_sim),
        row("steps that fell back", lambda r: count(r, "controller_failures")),
    ]
    if (s.get("figures") or {}).get("joint_limits"):
        rows += [
            row("violation steps, max excursion rad",
                lambda r: f"{int(r.get('constraint_violation_steps', 0))}, {sig(r.get('constraint_violation_max', 0), 2)}"),
            row("k = 0 prediction inside the limits at ±2σ by, rad",
                lambda r: sig(r["first_prediction_limit_margin"], 3) if is_number(r.get("first_prediction_limit_margin")) else "–"),
        ]
    return table(head, rows)


def ordering(s):
    e = {n: find(s, n)["tracking_error_max"] for n in ("LTI", "NL-Taylor", "LPV-EM", "LTI-Oracle")}
    ok = e["LTI"] > e["NL-Taylor"] > e["LPV-EM"] >= e["LTI-Oracle"]
    return ", ".join(sig(e[n], 3) for n in ("LTI", "NL-Taylor", "LPV-EM", "LTI-Oracle")), ok


def within(a, b, tol):
    return abs(a - b) <= tol * abs(b)


def qarm_table1_targets(s, _all):
    acc, nl, lpv = find(s, "LPV-EM-acc"), find(s, "NL-Taylor"), find(s, "LPV-EM")
    rti = find(s, "LPV-EM-RTI")
    values, ok = ordering(s)
    speed = ratio(nl, acc)
    t = acc["time_per_input_mean_s"]
    rows = [
        ["ordering LTI ≫ NL-Taylor > LPV-EM ≥ LTI-Oracle (tracking error)", values, "**holds**" if ok else "does not hold"],
        ["LPV-EM-acc ≤ 100 ms mean cycle (real time at Ts = 0.1 s)", ms(t) + " ms", verdict(t <= 0.1)],
        ["LPV-EM-acc ≥ 10× faster than NL-Taylor, same run (paper 1.2×)", times(speed), verdict(speed >= 10)],
        ["LPV-EM-RTI's error within 10 % of LPV-EM's",
         f"{sig(rti['tracking_error_max'], 3)} against {sig(lpv['tracking_error_max'], 3)}",
         verdict(within(rti["tracking_error_max"], lpv["tracking_error_max"], 0.1))],
    ]
    return table(["target", "this run", ""], rows)


def qarm_joint_limits_targets(s, summaries):
    runs = qarm_runs(s)
    fallbacks = sum(int(r.get("controller_failures", 0)) for r in runs)
    violations = sum(int(r.get("constraint_violation_steps", 0)) for r in runs)
    margins = [r["first_prediction_limit_margin"] for r in runs if is_number(r.get("first_prediction_limit_margin"))]
    values, ok = ordering(s)
    acc = find(s, "LPV-EM-acc")
    rows = [
        ["0 fallbacks in every row", str(fallbacks), verdict(fallbacks == 0)],
        ["0 violation steps, every k = 0 prediction inside the limits at ±2σ",
         f"{violations} steps, smallest margin {sig(min(margins), 3) if margins else '–'} rad",
         verdict(violations == 0 and all(m > 0 for m in margins))],
    ]
    base = summaries.get("qarm-table1")
    if base is not None:
        gp = [r for r in runs if r["name"] not in ("LTI-Oracle", "LTI")]
        same = all(within(r["tracking_error_max"], find(base, r["name"])["tracking_error_max"], 0.1) for r in gp)
        rows.append(["GP controllers' errors within 10 % of theirs without the limits (Table 1)",
                     ", ".join(sig(r["tracking_error_max"], 3) for r in gp), verdict(same)])
    rows += [
        ["ordering LTI ≫ NL-Taylor > LPV-EM ≥ LTI-Oracle", values, "**holds**" if ok else "does not hold"],
        ["LPV-EM-acc's mean cycle ≤ 31 ms", ms(acc["time_per_input_mean_s"]) + " ms",
         verdict(acc["time_per_input_mean_s"] <= 0.031)],
    ]
    return table(["target", "this run", ""], rows)


def qarm_targets(s, _all):
    acc, nl, lpv = find(s, "LPV-EM-acc"), find(s, "NL-Taylor"), find(s, "LPV-EM")
    rti = find(s, "LPV-EM-RTI")
    speed = ratio(nl, acc)
    t, tmax, trti = acc["time_per_input_mean_s"], acc["time_per_input_max_s"], rti["time_per_input_mean_s"]
    rti_ok = within(rti["tracking_error_max"], lpv["tracking_error_max"], 0.1)
    rows = [
        ["LPV-EM-acc ≥ 10× faster than NL-Taylor, same run", times(speed), verdict(speed >= 10)],
        ["hardware limit: LPV-EM-acc ≤ 10 ms mean cycle", ms(t) + " ms", verdict(t <= 0.010)],
        ["hardware limit: LPV-EM-acc ≤ 25 ms max cycle", ms(tmax) + " ms", verdict(tmax <= 0.025)],
        ["hardware limit: LPV-EM-acc ≥ 50× faster than NL-Taylor", times(speed), verdict(speed >= 50)],
        ["hardware limit: LPV-EM-RTI ≤ 3 ms mean cycle, error within 10 % of LPV-EM's",
         f"{ms(trti)} ms, {sig(rti['tracking_error_max'], 3)} against {sig(lpv['tracking_error_max'], 3)}",
         verdict(trti <= 0.003 and rti_ok)],
    ]
    return table(["target", "this run", ""], rows)


# ---------------------------------------------------------------------------------------------
# The online-learning example (docs/online.md).


def online(s, _all):
    off, on = find(s, "LPV-EM"), find(s, "LPV-EM-online")
    fig = s.get("figures") or {}

    def e(r, k, n=3):
        return sig(r.get(k), n)

    rows = [
        ["max ‖r − x‖∞, first period", e(off, "tracking_error_max_first_period"), e(on, "tracking_error_max_first_period")],
        ["max ‖r − x‖∞, last period", e(off, "tracking_error_max_last_period"), e(on, "tracking_error_max_last_period")],
        ["rms ‖r − x‖∞, first / last period",
         f"{e(off, 'tracking_error_rms_first_period', 2)} / {e(off, 'tracking_error_rms_last_period', 2)}",
         f"{e(on, 'tracking_error_rms_first_period', 2)} / {e(on, 'tracking_error_rms_last_period', 2)}"],
        ["max \\|μ − gd\\| over the velocities visited", e(off, "friction_error_max"),
         f"{e(on, 'friction_error_max_start')} at the start, {e(on, 'friction_error_max')} at the end"],
        ["iterations", iterations(off), iterations(on)],
        ["ms per input, mean / p99 / max (online: with the update)", cycle(off), cycle(on)],
        ["update, mean / max", "—", f"{us(on.get('update_time_mean_s'))} / {us(on.get('update_time_max_s'))}"],
        ["dictionary", str(int(fig.get("training_points_offline", 0))),
         f"{int(on['dictionary_size_start'])} → {int(on['dictionary_size_final'])} (budget {int(on['dictionary_budget'])})"],
        ["samples", "—",
         f"{int(on['samples_offered'])} offered, {int(on['samples_admitted'])} admitted, "
         f"{int(on['samples_evicted'])} evicted, {int(on['samples_rejected'])} rejected"],
        ["controller failures", str(int(off["controller_failures"])), str(int(on["controller_failures"]))],
    ]
    head = ["", f"LPV-EM ({int(fig.get('training_points_offline', 0))} samples offline)",
            f"LPV-EM-online ({int(fig.get('training_points_online_start', 0))} samples + the loop)"]
    return table(head, rows)


def online_targets(s, _all):
    off, on = find(s, "LPV-EM"), find(s, "LPV-EM-online")
    last_on, last_off = on["tracking_error_max_last_period"], off["tracking_error_max_last_period"]
    first_on = on["tracking_error_max_first_period"]
    t = on["time_per_input_mean_s"]
    rows = [
        ["online row's max error over the last period within 10 % of the offline row's (or below)",
         f"{sig(last_on, 3)} against {sig(last_off, 3)}", verdict(last_on <= 1.1 * last_off)],
        ["online row's first period visibly worse than its last",
         f"{sig(first_on, 3)} against {sig(last_on, 3)}", verdict(first_on > 2 * last_on)],
        ["online LPV-EM ≤ 1 ms per input (mean), update included", ms(t) + " ms", verdict(t <= 1e-3)],
    ]
    return table(["target", "this run", ""], rows)


# ---------------------------------------------------------------------------------------------
# The blocks: marker name -> (doc, summary key, renderer). The summary keys name one run each;
# DEFAULT_OUT is its --out folder under the build directory, as the docs' commands write it.

BLOCKS = [
    ("vanderpol", "docs/results.md", "vanderpol", vanderpol),
    ("vanderpol-targets", "docs/results.md", "vanderpol", vanderpol_targets),
    ("qarm-table1", "docs/results.md", "qarm-table1", qarm_table1),
    ("qarm-table1-targets", "docs/results.md", "qarm-table1", qarm_table1_targets),
    ("qarm", "docs/results.md", "qarm", qarm_table),
    ("qarm-targets", "docs/results.md", "qarm", qarm_targets),
    ("qarm-joint-limits", "docs/results.md", "qarm-joint-limits", qarm_table),
    ("qarm-joint-limits-targets", "docs/results.md", "qarm-joint-limits", qarm_joint_limits_targets),
    ("pendulum", "docs/results.md", "pendulum", pendulum),
    ("online", "docs/online.md", "online", online),
    ("online-targets", "docs/online.md", "online", online_targets),
]

DEFAULT_OUT = {
    "vanderpol": "vanderpol-results",
    "qarm-table1": "qarm-results-1e-2",
    "qarm": "qarm-results",
    "qarm-joint-limits": "qarm-results-limits",
    "pendulum": "pendulum-results",
    "online": "online-results",
}


def load(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def replace_block(text, name, lines, machine):
    begin, end = f"<!-- results:{name} -->", f"<!-- /results:{name} -->"
    i = text.find(begin)
    j = text.find(end, i + len(begin)) if i >= 0 else -1
    if i < 0 or j < 0:
        raise LookupError(f"markers {begin} … {end} not found")
    old = text[i + len(begin):j].strip("\n").split("\n")
    if machine is None:
        machine_line = next((l for l in old[:1] if l.startswith("Machine:")), None)
    else:
        machine_line = f"Machine: {machine}."
    body = ([machine_line, ""] if machine_line else []) + lines
    return text[:i + len(begin)] + "\n" + "\n".join(body) + "\n" + text[j:]


def main(argv):
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="runs and their default --out folders: " +
                                ", ".join(f"{k} = BUILD/{v}" for k, v in DEFAULT_OUT.items()))
    p.add_argument("--check", action="store_true", help="change nothing; exit 1 if a doc differs")
    p.add_argument("--build", default=os.path.join(root, "build", "release"),
                   help="the folder that holds the runs' --out folders (default build/release)")
    p.add_argument("--summary", action="append", default=[], metavar="RUN=PATH",
                   help="the summary.json of one run, instead of BUILD/<folder>/summary.json")
    p.add_argument("--only", help="comma-separated runs to regenerate (default: all)")
    p.add_argument("--machine", help="the machine the runs were measured on (the blocks' first line)")
    p.add_argument("--root", default=root, help="the repository (default: this script's)")
    a = p.parse_args(argv)

    paths = {k: os.path.join(a.build, v, "summary.json") for k, v in DEFAULT_OUT.items()}
    for item in a.summary:
        key, _, path = item.partition("=")
        if key not in paths or not path:
            p.error(f"--summary {item}: expected RUN=PATH with RUN one of {', '.join(paths)}")
        paths[key] = path
    only = set(a.only.split(",")) if a.only else set(paths)
    unknown = only - set(paths)
    if unknown:
        p.error(f"--only: unknown runs {', '.join(sorted(unknown))}")

    summaries, status = {}, 0
    for key, path in paths.items():
        if key not in only and key != "qarm-table1":
            continue
        try:
            summaries[key] = load(path)
        except (OSError, ValueError) as e:
            if key in only:
                print(f"results_tables: {key}: {e}", file=sys.stderr)
                status = 2

    docs = {}
    for name, doc, key, render in BLOCKS:
        if key not in only or key not in summaries:
            continue
        path = os.path.join(a.root, doc)
        if path not in docs:
            with open(path, encoding="utf-8") as f:
                docs[path] = [f.read(), None]
            docs[path][1] = docs[path][0]
        try:
            docs[path][1] = replace_block(docs[path][1], name, render(summaries[key], summaries), a.machine)
        except (LookupError, KeyError) as e:
            print(f"results_tables: {doc}: {name}: {e}", file=sys.stderr)
            status = 2

    for path, (old, new) in docs.items():
        rel = os.path.relpath(path, a.root)
        if old == new:
            print(f"{rel}: in sync")
        elif a.check:
            print(f"{rel}: differs from the summaries (run scripts/results_tables.py to rewrite it)")
            status = max(status, 1)
        else:
            with open(path, "w", encoding="utf-8") as f:
                f.write(new)
            print(f"{rel}: rewritten")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
