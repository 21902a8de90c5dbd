"""Where the ALL ADD-S AUC goes: each instance loses min(ADD-S, 10 cm)/10 cm of a point (VOC-ish approx)."""
import csv, sys, numpy as np
for p in sys.argv[1:]:
    rows = list(csv.DictReader(open(p)))
    n = len(rows); cats = {"undetected": 0.0, ">5cm": 0.0, "2-5cm": 0.0, "<2cm": 0.0}
    per = {}
    for r in rows:
        d = float(r['adds_m']) if r['found'] == '1' and r['adds_m'] not in ('', 'inf', 'nan') else np.inf
        loss = min(d, 0.1) / 0.1
        k = "undetected" if r['found'] != '1' else ">5cm" if d > 0.05 else "2-5cm" if d > 0.02 else "<2cm"
        cats[k] += loss; per.setdefault(r['object'], {}).setdefault(k, 0.0)
        per[r['object']][k] += loss
    print(p, {k: round(100 * v / n, 1) for k, v in cats.items()})
    for o, c in per.items(): print("   ", o, {k: round(100 * v / n, 1) for k, v in c.items()})
