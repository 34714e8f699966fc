"""Bit-identity of chunked predictions (E, U, S) under named predictor mutants vs the original, on random configs.

Run inside mutmut's ``mutants/`` directory (the mutated copy of the tree), for example
``cd mutants && PYTHONPATH=. python ../tests/mutation/bitcheck_predictor.py SEED COUNT $(cat ../tests/mutation/run12_predictor_mutants.txt)``.
Prints per mutant: identical / DIFFERS (max abs diff) / RAISES.  Used for the (a) verdicts of run 12
(tests/MUTATION.md): seeds 1 (300 configurations) and 7 (800).
"""
import sys, numpy as np
from mutmut.mutation.trampoline import set_mutant_under_test
from reference.error_dynamics import zoh_discretize
from reference.mpc.predictor import Predictor

def configs(seed, count):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.integers(1, 7)); delta = 0.01
        m = int(rng.integers(0, 4)); frac = float(rng.choice([0.0, 0.4]))
        mm = int(rng.integers(0, 4)); H = int(rng.integers(1, 16))
        eq = rng.random() < 0.5
        lam = np.full(n, -10.0) if eq else -rng.uniform(2, 20, n)
        nb = int(rng.integers(1, 4))
        bt = np.sort(rng.integers(0, nb, H)) if rng.random() < 0.7 else rng.integers(-1, nb, H)
        if rng.random() < 0.3:
            bt[: int(rng.integers(0, H + 1))] = -1
        params = []
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.3]
        for b in range(nb):
            for i in range(n):
                if rng.random() < 0.8:
                    params.append((b, i, i))
            for i, j in pairs:
                params += [(b, i, j), (b, j, i)]
        params = np.array(params, int).reshape(-1, 3)
        if rng.random() < 0.2 and len(params):
            params = params[rng.permutation(len(params))]  # unsorted blocks
        if rng.random() < 0.05:
            params = np.zeros((0, 3), int)
        theta = rng.normal(0, 5, len(params))
        Eh = rng.normal(0, 0.3, (mm + 1, n, 2)); uh = rng.normal(0, 0.3, (m + 1, n, 2))
        out.append((lam, delta, (m + frac) * delta, mm, H, bt, params, theta, Eh, uh))
    return out

def run_all(cfgs):
    res = []
    for lam, delta, tca, mm, H, bt, params, theta, Eh, uh in cfgs:
        model = zoh_discretize(lam, delta, tca)
        try:
            p = Predictor(model, mm, H, bt, params, method="chunked")
            pr = p.run(theta, Eh, uh)
            res.append((pr.E.copy(), pr.U.copy(), pr.S.copy()))
        except Exception as e:
            res.append(("raise", type(e).__name__, str(e)[:80]))
    return res

if __name__ == "__main__":
    cfgs = configs(int(sys.argv[1]), int(sys.argv[2]))
    names = sys.argv[3:]
    set_mutant_under_test("")
    ref = run_all(cfgs)
    assert not any(isinstance(r[0], str) for r in ref), [r for r in ref if isinstance(r[0], str)][:3]
    for name in names:
        set_mutant_under_test(name)
        got = run_all(cfgs)
        set_mutant_under_test("")
        raises = [g for g in got if isinstance(g[0], str)]
        diff, ndiff = 0.0, 0
        for r, g in zip(ref, got):
            if isinstance(g[0], str):
                continue
            same = all(a.shape == b.shape and np.array_equal(a, b) for a, b in zip(r, g))
            if not same:
                ndiff += 1
                diff = max(diff, max(float(np.max(np.abs(a - b))) if a.shape == b.shape and a.size else np.inf for a, b in zip(r, g)))
        verdict = "identical" if not raises and not ndiff else f"DIFFERS in {ndiff} (max {diff:.3g}), raises in {len(raises)} {raises[:1]}"
        print(name.split('.')[-1], verdict, flush=True)
