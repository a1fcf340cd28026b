"""The foreign-skeleton tables of ``docs/mocap.md``, made from the runs' JSON.

``python -m docs.tools.foreign_table RUNS [--fill FILE ...]`` reads, in the folder RUNS:
``FIG.write.json`` (``posetrace data write-foreign ... --json``), ``FIG.inspect.json``
(``posetrace data inspect FILE --json`` on one of its files) and ``FIG.eval.json``
(``posetrace eval --data poses.npz --test-data FIG.paired.npz --json``) for every
figure of :data:`core.retarget.figures.FIGURES` that has them, and ``cmu.eval.json``
(``posetrace eval --data poses.npz --json``). It prints the tables, or with ``--fill``
writes them between the markers ``<!-- foreign:NAME -->`` and ``<!-- /foreign:NAME -->``
of each FILE (NAME: ``sets``, ``table1``, ``photo``, ``summary``), so no number in
the document is typed by hand.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from core.evaluation.evaluate import METHODS

CMU_ROW = "CMU held out (subjects 02 13 17 86 131)"


def _load(p: Path) -> dict | None:
    return json.loads(p.read_text()) if p.is_file() and p.stat().st_size else None


def load_runs(runs: Path) -> dict:
    """Every figure's write / inspect / eval JSON that exists, and the CMU evaluation."""
    from core.retarget.figures import FIGURES

    figs = {}
    for name in FIGURES:
        w = _load(runs / f"{name}.write.json")
        if w is None:
            continue
        figs[name] = {
            "write": w,
            "inspect": _load(runs / f"{name}.inspect.json"),
            "eval": _load(runs / f"{name}.eval.json"),
        }
    return {"cmu": _load(runs / "cmu.eval.json"), "figures": figs}


def _row(cells) -> str:
    return "| " + " | ".join("" if c is None else str(c) for c in cells) + " |"


def sets_table(d: dict) -> str:
    lines = [
        "| figure | what it is | clips / frames | recognised as | rest found | read back: "
        "mean cm | median | p95 | max | p95 of a pose's mean |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, f in d["figures"].items():
        w, i = f["write"], f["inspect"] or {}
        r = w["roundtrip_cm"]
        rec = (
            f"{i.get('scheme')} (up {i.get('up')}, {i.get('unit')}; "
            f"joints not used: {len(i.get('ignored', []))}, unmapped: {len(i.get('unmapped', []))})"
            if i
            else ""
        )
        lines.append(
            _row(
                [
                    f"`{name}`",
                    w["note"],
                    f"{w['clips']} / {w['frames']}",
                    rec,
                    i.get("rest"),
                    r["mean"],
                    r["median"],
                    r["p95"],
                    r["max"],
                    r["pose_mean_p95"],
                ]
            )
        )
    return "\n".join(lines)


def _eval_rows(d: dict):
    if d["cmu"]:
        yield CMU_ROW, d["cmu"]
    for name, f in d["figures"].items():
        if f["eval"]:
            yield f"`{name}`", f["eval"]


def _capped(details: dict) -> str:
    """The methods some of whose solves the 5 s time cap cut (a loaded machine), with
    the share of their solves it cut."""
    cut = [f"{m} {v['time_limited']:.0%}" for m, v in details.items() if v.get("time_limited")]
    return ", ".join(cut) or "none"


def _best(vals: dict) -> str:
    return min(vals, key=vals.get) if vals else ""


def _ratio(vals: dict) -> str:
    return f"{vals['MFA'] / vals['IK']:.3f}" if vals.get("IK") and "MFA" in vals else ""


def table1_table(d: dict) -> str:
    """Table-1 protocol, full database: mean cm per method, MFA / IK, the best."""
    lines = [
        "| test poses | n | nearest training pose cm | "
        + " | ".join(METHODS)
        + " | MFA / IK | best | MFA median cm | solves cut by the time cap |",
        "|---|" + "---|" * (len(METHODS) + 6),
    ]
    for name, r in _eval_rows(d):
        t = r["table1"]["full"]
        med = r["details"]["table1"]["full"].get("MFA", {}).get("median_cm")
        lines.append(
            _row(
                [name, r["config"]["n_test"], r["nearest_training_pose_cm"]["mean"]]
                + [t.get(m) for m in METHODS]
                + [_ratio(t), _best(t), med, _capped(r["details"]["table1"]["full"])]
            )
        )
    return "\n".join(lines)


def _hypotheses(r: dict, key: str) -> str:
    """MFA's depth hypotheses: the first answer (the consensus of the minima) / the best
    of the three, cm."""
    if key == "photo":  # posetrace solve's thorough search
        h = r.get("photo_hypotheses") or {}
        a, b = h.get("first_cm"), h.get("best_of_3_cm")
    else:
        h = (r.get("photo_ideal_hypotheses") or {}).get("MFA") or {}
        a, b = h.get("first_mean_cm"), h.get("best_of_n_mean_cm")
    return f"{a} / {b}" if a is not None and b is not None else ""


def photo_table(d: dict) -> str:
    """The honest photo case (PA-MPJPE cm, with the floor) and the ideal one beside it."""
    lines = [
        "| test poses | case | n | "
        + " | ".join(METHODS)
        + " | MFA / IK | best | MFA, 3 hypotheses: first / best | floor cm "
        + "| solves cut by the time cap |",
        "|---|---|" + "---|" * (len(METHODS) + 6),
    ]
    for name, r in _eval_rows(d):
        for case, key in (("honest", "photo"), ("ideal", "photo_ideal")):
            v = r.get(key) or {}
            if not v:
                continue
            n = (r.get("photo_config") or {}).get("n_test") if key == "photo" else None
            n = n if n is not None else r["config"]["n_test"]
            floor = r.get("photo_floor_cm") if key == "photo" else ""
            lines.append(
                _row(
                    [name, case, n]
                    + [v.get(m) for m in METHODS]
                    + [_ratio(v), _best(v), _hypotheses(r, key), floor]
                    + [_capped(r["details"].get(key, {}))]
                )
            )
    return "\n".join(lines)


def summary(d: dict) -> str:
    """One sentence: MFA / IK on CMU's held-out poses against the foreign sets' range."""
    figs = [(n, f["eval"]) for n, f in d["figures"].items() if f["eval"]]
    if not d["cmu"] or not figs:
        return ""

    def rng(key, sub=None):
        vals = []
        for _, r in figs:
            t = r[key][sub] if sub else r.get(key) or {}
            if t.get("IK") and "MFA" in t:
                vals.append(t["MFA"] / t["IK"])
        if not vals:
            return "n/a"
        lo, hi = f"{min(vals):.2f}", f"{max(vals):.2f}"
        return lo if lo == hi else f"{lo}-{hi}"

    c = d["cmu"]
    ph = c.get("photo") or {}
    cmu_ph = f"{ph['MFA'] / ph['IK']:.2f}" if ph.get("IK") else "n/a"
    return (
        f"MFA / IK on the CMU held-out poses {c['table1']['full']['MFA'] / c['table1']['full']['IK']:.2f} "
        f"(Table 1) and {cmu_ph} (honest photo case); on the same poses through {len(figs)} "
        f"foreign skeleton{'s' if len(figs) > 1 else ''} {rng('table1', 'full')} and {rng('photo')}."
    )


def fill(path: Path, parts: dict[str, str]) -> None:
    """Replace the text between each ``<!-- foreign:NAME -->`` / ``<!-- /foreign:NAME -->``
    pair of ``path`` with ``parts[NAME]`` (a document holds any of them, at least one)."""
    text = path.read_text()
    found = 0
    for name, body in parts.items():
        pat = re.compile(
            rf"(<!-- foreign:{name} -->\n)(?:.*?\n)?(<!-- /foreign:{name} -->)", re.DOTALL
        )
        text, n = pat.subn(
            lambda m, b=body: m.group(1) + (b + "\n" if b else "") + m.group(2), text
        )
        found += n
    if not found:
        names = ", ".join(parts)
        raise SystemExit(f"{path}: no <!-- foreign:NAME --> markers (NAME: {names})")
    path.write_text(text)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m docs.tools.foreign_table", description=__doc__)
    ap.add_argument("runs", type=Path, help="folder of the runs' JSON files")
    ap.add_argument("--fill", type=Path, nargs="*", default=[], help="documents to fill")
    args = ap.parse_args(argv)
    d = load_runs(args.runs)
    parts = {
        "sets": sets_table(d),
        "table1": table1_table(d),
        "photo": photo_table(d),
        "summary": summary(d),
    }
    if not args.fill:
        print("\n\n".join(parts.values()))
    for p in args.fill:
        fill(p, parts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
