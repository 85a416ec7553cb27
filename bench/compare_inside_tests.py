"""Inside tests compared: ray parity (1, 3, 5 rays) and the hierarchical winding number (beta = 2)
against the exact winding number, on 20000 random points around the teapot (closed) and the bunny
(open at its base). Usage: PYTHONPATH=<build>/python python3 bench/compare_inside_tests.py <scenes dir>
(docs/queries.md records its output)."""
import numpy as np, cutrace, sys
for name in ["teapot.ply", "bunny.ply"]:
    m = cutrace.load(f"{sys.argv[1]}/{name}")
    s = cutrace.RaycastingScene(device="cpu"); s.add_triangles(m)
    lo, hi = m.vertices.min(0), m.vertices.max(0)
    q = np.random.default_rng(0).uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), (20000, 3)).astype(np.float32)
    w = s.compute_occupancy(q, method="winding")
    ex = (s.compute_winding_number(q, beta=np.inf) > 0.5).astype(np.float32)
    line = [name, f"winding(beta=2) vs exact {np.mean(w == ex):.4f}"]
    for k in (1, 3, 5):
        p = s.compute_occupancy(q, nsamples=k)
        line.append(f"parity n={k} vs winding {np.mean(p == w):.4f}")
    print("; ".join(line))
