"""The README's world-frame table (issue 10) from the per-scenario rows of four `nnws eval` runs.

Run first, from the repository root:
    nnws eval --n 1000 --methods network,refined,reference --workers 2 --out results/eval
    nnws eval --frame world --resolution R --n 1000 --methods network,refined --workers 2 --out results/eval_world_R
for R = 0.2, 0.1, 0.05; then `python benchmarks/world_frame_table.py`. "Tight" is the problems whose
reference clearance in the window frame is at most 0.2 m; "ok but rejected" counts refined results that
claim `solved` while the exact checker rejects them.
"""
import csv, statistics
base = list(csv.DictReader(open('results/eval/per_scenario.csv')))
tight = {r['scenario'] for r in base if r['method'] == 'reference' and float(r['min_clearance']) <= 0.2}
print(f"tight subset: {len(tight)} problems")
print("| frame | network | refined | network, clearance <= 0.2 m | refined, clearance <= 0.2 m | refined median [ms] | network median [ms] | ok=True rejected |")
print("|---|---|---|---|---|---|---|---|")
for label, path in [("window 0.2 m", "results/eval"), ("world 0.2 m", "results/eval_world_0.2"),
                    ("world 0.1 m", "results/eval_world_0.1"), ("world 0.05 m", "results/eval_world_0.05")]:
    try:
        rows = list(csv.DictReader(open(path + '/per_scenario.csv')))
    except FileNotFoundError:
        continue
    out = [label]
    for subset in (None, tight):
        for m in ('network', 'refined'):
            rs = [r for r in rows if r['method'] == m and r['status'] != 'invalid' and (subset is None or r['scenario'] in subset)]
            out.append(f"{100 * sum(r['feasible'] == 'True' for r in rs) / len(rs):.1f} % ({len(rs)})")
    for m in ('refined', 'network'):
        out.append(f"{statistics.median(float(r['time_ms']) for r in rows if r['method'] == m):.1f}")
    bad = sum(1 for r in rows if r['method'] == 'refined' and r['status'] == 'solved' and r['feasible'] != 'True')
    out.append(str(bad))
    print("| " + " | ".join(out) + " |")
