"""Translation-error shares of arms' errors.csv (sphpose eval): per file the found instances, the median te and the shares
under 2 / 5 cm and over 10 cm, ADD-S under 2 cm / over 10 cm, then per object.

    .venv/bin/python results/trials/views-s32/te_share.py runs/RUN/test/ARM/errors.csv ...
"""
import sys, csv, numpy as np
from collections import defaultdict
for f in sys.argv[1:]:
    rows = [r for r in csv.DictReader(open(f)) if r["found"] == "1"]
    te = np.array([float(r["te_m"]) for r in rows]); ad = np.array([float(r["adds_m"]) for r in rows])
    print(f, len(rows), "te med %.3f  te<2cm %.2f  te<5cm %.2f  te>10cm %.2f | adds<2cm %.2f adds>10cm %.2f" % (
        np.median(te), (te < .02).mean(), (te < .05).mean(), (te > .1).mean(), (ad < .02).mean(), (ad > .1).mean()))
    g = defaultdict(list)
    for r in rows: g[r["object"]].append(r)
    for o, lst in g.items():
        t = np.array([float(r["te_m"]) for r in lst]); re = np.array([float(r["re_deg"]) for r in lst]); a = np.array([float(r["adds_m"]) for r in lst])
        print(f"  {o:11s} n {len(lst):3d} te med {np.median(t):.3f} te>10cm {(t>.1).mean():.2f} re med {np.median(re):6.1f} adds med {np.median(a):.3f}")
