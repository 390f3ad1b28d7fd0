import json, sys
F1, F2 = 1.0, 3.0
def p0(order, first, full):
    cost, start, size = 0, 0, 1
    while start < len(order):
        g = order[start:start+size]
        cost += F1*len(g) + F2*sum(not first[i] for i in g)
        if not all(full[i] for i in g): return cost, False
        start += size; size *= 2
    return cost, True
def pm(order, first, full, M, immediate_after=None):
    """first rounds one group at a time (1,2,4...); misses deferred; fail once misses > M; then second rounds."""
    cost, misses, start, size = 0, [], 0, 1
    while start < len(order):
        g = order[start:start+size]
        cost += F1*len(g)
        misses += [i for i in g if not first[i]]
        if len(misses) > M: return cost, False
        start += size; size *= 2
    for i in misses:
        cost += F2
        if not full[i]: return cost, False
    return cost, True
def hybrid(order, first, full, M):
    """first rounds one at a time after a miss... : after the first miss, first rounds of single targets up to 2 more, else second round"""
    cost, misses, pos = 0, [], 0
    # same groups as p0 until first miss
    start, size = 0, 1
    while start < len(order):
        g = order[start:start+size]
        cost += F1*len(g)
        misses += [i for i in g if not first[i]]
        if len(misses) > M: return cost, False
        if misses:
            # decide: second round of misses now
            for i in misses:
                cost += F2
                if not full[i]: return cost, False
            misses_done = len(misses)
            # continue with remaining targets, counting past misses against M
            rest = order[start+size:]
            M2 = M - misses_done
            extra = []
            s2, sz2 = 0, 1
            while s2 < len(rest):
                g2 = rest[s2:s2+sz2]
                cost += F1*len(g2)
                extra += [i for i in g2 if not first[i]]
                if len(extra) > M2: return cost, False
                for i in [i for i in g2 if not first[i]]:
                    cost += F2
                    if not full[i]: return cost, False
                s2 += sz2; sz2 *= 2
            return cost, True
        start += size; size *= 2
    return cost, True
for f in sys.argv[1:]:
    rows = [json.loads(l) for l in open(f)]
    print(f, len(rows))
    base = [p0(r['order'], r['first'], r['full']) for r in rows]
    print('  P0 cost %.0f feasible %d' % (sum(c for c, _ in base), sum(v for _, v in base)))
    for M in (1, 2, 3):
        res = [pm(r['order'], r['first'], r['full'], M) for r in rows]
        lost = sum(b[1] and not p[1] for b, p in zip(base, res))
        print('  defer M=%d cost %.0f feasible %d lost %d' % (M, sum(c for c, _ in res), sum(v for _, v in res), lost))
        res = [hybrid(r['order'], r['first'], r['full'], M) for r in rows]
        lost = sum(b[1] and not p[1] for b, p in zip(base, res))
        print('  immediate M=%d cost %.0f feasible %d lost %d' % (M, sum(c for c, _ in res), sum(v for _, v in res), lost))
    import collections
    print('  first-round misses of robots:', sorted(collections.Counter(sum(not x for x in r['first']) for r in rows).items()))
    print('  verdict mismatch P0 vs logged', sum(b[1] != r['verdict'] for b, r in zip(base, rows)))
