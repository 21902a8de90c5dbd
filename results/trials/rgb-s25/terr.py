"""Per-object median translation error of predictions CSVs, split into depth and image plane.

    .venv/bin/python results/trials/rgb-s25/terr.py datasets/synthetic-mini P1/predictions.csv [P2 ...]

Per object and pooled: median |Δz| (cm, and relative to the GT depth), the image-plane error at the
predicted depth (cm) and |Δt| (cm); the highest-scored prediction of each GT instance of the test split.
"""
import csv, glob, json, sys
import numpy as np
ds = sys.argv[1]
gt = {}
for f in glob.glob(f"{ds}/test/*/scene_gt.json"):
    sid = int(f.split("/")[-2])
    for im, objs in json.load(open(f)).items():
        for o in objs:
            gt[(sid, int(im), o["obj_id"])] = np.array(o["cam_t_m2c"]) / 1000
names = {1: "bowl", 2: "brick", 3: "clamp", 4: "print_box", 5: "drill", 6: "mug"}
for p in sys.argv[2:]:
    rows = list(csv.DictReader(open(p)))
    per = {}
    best = {}
    for r in rows:
        k = (int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"]))
        if k not in gt: continue
        if k in best and best[k][0] >= float(r["score"]): continue
        t = np.array([float(x) for x in r["t"].split()]) / 1000
        best[k] = (float(r["score"]), t)
    for k, (s, t) in best.items():
        g = gt[k]
        per.setdefault(k[2], []).append((abs(t[2] - g[2]), np.linalg.norm(t[:2] - g[:2] * t[2] / g[2]), np.linalg.norm(t - g), abs(t[2]-g[2])/g[2]))
    print(p)
    allv = []
    for o in sorted(per):
        a = np.array(per[o]); allv.append(a)
        print(f"  {names[o]:10s} n={len(a):3d} |dz| {np.median(a[:,0])*100:5.1f} cm ({np.median(a[:,3])*100:4.1f} %)  xy(at pred z) {np.median(a[:,1])*100:5.1f} cm  |dt| {np.median(a[:,2])*100:5.1f} cm")
    a = np.concatenate(allv)
    print(f"  {'ALL':10s} n={len(a):3d} |dz| {np.median(a[:,0])*100:5.1f} cm ({np.median(a[:,3])*100:4.1f} %)  xy {np.median(a[:,1])*100:5.1f} cm  |dt| {np.median(a[:,2])*100:5.1f} cm")
