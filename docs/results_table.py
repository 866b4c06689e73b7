"""Rewrites the 'ours' and 'met' columns of docs/results.md's table from a scenario JSON.

    ./target/release/auv-sim scenario all --seeds 1-3 --json results.json
    python3 docs/results_table.py results.json     # run from the repository root

Each table row whose scenario and figure are in the JSON gets seeds 1, 2 and 3's values and
how many of them meet the row's target; the other columns and every other line stay as they are.
"""
import json, re, sys
rows = json.load(open(sys.argv[1]))
by = {}
for r in rows:
    by.setdefault(r['scenario'], {})[r['seed']] = r['figures']
def fmt(x):
    if abs(x) < 1: return '%.3f' % x
    return '%#.3g' % x
ops = {'<': lambda a, b: a < b, '<=': lambda a, b: a <= b, '==': lambda a, b: a == b, '>=': lambda a, b: a >= b, '>': lambda a, b: a > b}
out = []
for line in open('docs/results.md'):
    m = re.match(r'^\| `([a-z0-9-]+)` \| `([a-z0-9_]+)` \| (.*?) \| (.*?) \| (.*?) \| (.*?) \|$', line.rstrip('\n'))
    if m and m.group(1) in by:
        sc, fig, dis, target, _, _ = m.groups()
        vals = [by[sc].get(s, {}).get(fig) for s in (1, 2, 3)]
        if all(v is not None for v in vals):
            op, thr = target.split()
            thr = float(thr)
            met = sum(1 for v in vals if ops[op](v, thr))
            line = f'| `{sc}` | `{fig}` | {dis} | {target} | {" / ".join(fmt(v) for v in vals)} | {met}/3 |\n'
    out.append(line)
open('docs/results.md', 'w').writelines(out)
