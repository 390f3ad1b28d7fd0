import csv, sys, statistics
def load(p):
    return {r['task']: r for r in csv.DictReader(open(p))}
u, g = load(sys.argv[1]), load(sys.argv[2])
for name, d in (('universal', u), ('genetic', g)):
    f = [r for r in d.values() if r['found'] == 'true']
    print(name, 'found', len(f), 'proven', sum(r['proven_infeasible'] == 'true' for r in d.values()),
          'median evals', statistics.median(int(r['first_evaluations']) for r in f) if f else None,
          'mean time', round(statistics.mean(float(r['first_seconds']) for r in f), 3) if f else None)
common = [t for t in u if u[t]['found'] == 'true' and g[t]['found'] == 'true']
mu = statistics.mean(float(u[t]['first_seconds']) for t in common); mg = statistics.mean(float(g[t]['first_seconds']) for t in common)
print('common', len(common), 'ratio', round(mu / mg, 3), round(mu, 3), round(mg, 3))
print('only universal', [t for t in u if u[t]['found'] == 'true' and g[t]['found'] != 'true'])
print('only genetic', [t for t in u if u[t]['found'] != 'true' and g[t]['found'] == 'true'])
print('slowest universal', sorted((round(float(u[t]['first_seconds']), 2), u[t]['first_evaluations'], t) for t in common)[-5:])
