#!/usr/bin/env python3
"""Table of what the BCD acceptance margin and the P-step penalty change (issue 14).

Reads the sweep.csv files of examples/studies/bcd-margin-pstep*.toml (after `rsma-iov sweep`,
each sweep directory holds sweep.csv) and prints a Markdown table: per case, scheme and setting
the objective F of (19a), the FEEL latency, the BCD status and iterations, and the change of F
against the old setting (margin 0, P-step off). Every number comes from the CSVs.

    python3 bench/studies/bcd_margin_pstep.py out/bcd-margin-pstep/sweep.csv out/bcd-margin-pstep-s2/sweep.csv
"""
import csv
import re
import sys


def rows(paths):
    for p in paths:
        with open(p, newline="") as f:
            yield from csv.DictReader(f)


def col(row, scheme, field):
    """The value of `<...>scheme.field` in a flattened row ('' when absent)."""
    pat = re.compile(rf"(^|\.){scheme}\.{field}$")
    for k, v in row.items():
        if k and pat.search(k):
            return v
    return ""


def main(paths):
    if not paths:
        sys.exit(__doc__)
    table = {}
    for r in rows(paths):
        case = f"{r['point.scenario.name']} {r['point.scenario.weather']}"
        margin = float(r["point.bcd.accept_margin"])
        pstep = r["point.bcd.p_step_penalty"].lower() == "true"
        for s in ("rsma", "mulp", "noma"):
            obj = col(r, s, "objective")
            if obj == "" and col(r, s, "bcd_status") == "":
                continue
            table[(case, s, margin, pstep)] = {
                "objective": float(obj) if obj else None,
                "latency": col(r, s, "feel_latency_s"),
                "status": col(r, s, "bcd_status"),
                "iterations": col(r, s, "bcd_iterations"),
            }
    print("| case | scheme | margin | P-step | F (19a) | change vs margin 0, P-step off | FEEL latency [s] | BCD status | BCD iterations |")
    print("|---|---|---|---|---|---|---|---|---|")
    for key in sorted(table):
        case, s, margin, pstep = key
        v = table[key]
        old = table.get((case, s, 0.0, False), {}).get("objective")
        if v["objective"] is None:
            f, change = "never delivered", ""
        else:
            f = f"{v['objective']:.3f}"
            change = (
                "" if old is None or (margin == 0.0 and not pstep)
                else f"{v['objective'] - old:+.3f} ({(v['objective'] - old) / old:+.2e})"
            )
        lat = f"{float(v['latency']):.2f}" if v["latency"] else "never"
        print(f"| {case} | {s} | {margin:g} | {'on' if pstep else 'off'} | {f} | {change} | {lat} | {v['status']} | {v['iterations']} |")


if __name__ == "__main__":
    main(sys.argv[1:])
