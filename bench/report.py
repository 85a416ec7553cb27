#!/usr/bin/env python3
"""Turns the benchmark result files (bench/results/*.jsonl, written by `cutrace bench` and by the
peers in bench/peers/) into docs/benchmarks.md and its plots (docs/images/bench_*.png). Every
figure in that page comes from a record; nothing is typed by hand.

    python3 bench/report.py [--results bench/results] [--out docs/benchmarks.md] [--images docs/images]

The plots need matplotlib (scripts/install.sh installs it); without it the tables are written
alone and a message says so.
"""
import argparse
import glob
import json
import os
from collections import defaultdict

try:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:  # tables only
    plt = None

KINDS = ["primary", "shadow", "ao", "diffuse"]
ACCEL_ORDER = ["brute", "grid", "hgrid", "bvh", "bvh-stackless", "kdtree", "cwbvh", "embree"]
PEER_ACCELS = {"embree"}


def accel_name(r):
    """The structure, with its BVH builder when it is not the default SAH build ("bvh/ploc")."""
    b = r.get("builder")
    return r["accel"] + ("/" + b if b and b != "sah" else "")


def load(folder):
    recs = []
    for path in sorted(glob.glob(os.path.join(folder, "*.jsonl"))):
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line:
                    r = json.loads(line)
                    r["_file"] = os.path.basename(path)
                    recs.append(r)
    return recs


def fmt(x, nd=1):
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:,.{nd}f}"
    return f"{x:,}"


def rate_str(rate):
    if rate is None:
        return "—"
    return f"{rate:,.2f}" if rate >= 1 else f"{rate:.3g}"


def card_short(card):
    return card.split(",")[0]


def table(rows, header):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def accel_key(a):
    return (ACCEL_ORDER.index(a) if a in ACCEL_ORDER else len(ACCEL_ORDER), a)


def kind_key(k):
    return (KINDS.index(k) if k in KINDS else len(KINDS), k)


def is_peer(r):
    return r["accel"] in PEER_ACCELS


def latest(recs, key):
    """The newest record (by date) for each key(record)."""
    best = {}
    for r in recs:
        k = key(r)
        if k not in best or r["date"] > best[k]["date"]:
            best[k] = r
    return best


def best_peer(recs):
    """Per (card, scene, kind, rays digest or image size): the fastest validated peer record."""
    best = {}
    for r in recs:
        if not is_peer(r) or r.get("mrays_per_s") is None:
            continue
        k = (r["accel"], r["card"], r["scene"], r["ray_kind"], r.get("rays_digest") or (r["width"], r["height"]))
        if k not in best or r["mrays_per_s"] > best[k]["mrays_per_s"]:
            best[k] = r
    return list(best.values())


def same_rays(a, b):
    """Whether two records traced the same rays: the digest when both carry one, else the same
    view, kind and image size (the camera convention and the bit-identical CPU/GPU hits make
    those the same rays too, which the digests confirm wherever they exist)."""
    if a["scene"] != b["scene"] or a["ray_kind"] != b["ray_kind"]:
        return False
    if a.get("rays_digest") and b.get("rays_digest"):
        return a["rays_digest"] == b["rays_digest"]
    return (a["width"], a["height"]) == (b["width"], b["height"])


# ---- tables ---------------------------------------------------------------------------------

def device_tables(recs):
    lines = []
    groups = defaultdict(list)
    for r in recs:
        groups[(r["device"], card_short(r["card"]))].append(r)
    for (device, card), rs in sorted(groups.items()):
        lines += [f"## {device.upper()}: {card}", ""]
        has_kv = any(r.get("kernel_variant") for r in rs)
        has_share = any(r.get("intersect_share") is not None for r in rs)
        header = ["scene", "tris", "accel", "variant"] + (["kernel variant"] if has_kv else []) + [
            "rays", "image", "count", "threads", "ms (median)", "Mrays/s", "nodes/ray", "prims/ray"] + (
            ["intersect share"] if has_share else []) + ["build ms", "bytes", "valid", "commit", "date", "file"]
        rows = []
        for r in sorted(rs, key=lambda r: (r["scene"], accel_key(r["accel"]), accel_name(r), r["variant"], r.get("kernel_variant") or "",
                                           kind_key(r["ray_kind"]), r["width"])):
            threads = r["card"].rsplit(",", 1)[-1].replace("threads", "").strip() if device == "cpu" else "—"
            variant = r["variant"] + (f' ({r["cpu_traversal"]} traversal)' if r.get("cpu_traversal") and r["accel"] == "bvh" else "")
            row = [r["scene"], fmt(r["triangles"]), accel_name(r), variant]
            row += [r.get("kernel_variant") or "—"] if has_kv else []
            row += [r["ray_kind"], f'{r["width"]}×{r["height"]}', fmt(r["rays"]), threads, fmt(r["ms_median"], 2),
                    rate_str(r.get("mrays_per_s")), fmt(r.get("nodes_per_ray"), 1), fmt(r.get("prims_per_ray"), 1)]
            row += [fmt(r.get("intersect_share"), 2)] if has_share else []
            row += [fmt(r.get("build_ms"), 1), fmt(r.get("accel_bytes")), r["validation"], r["commit"], r["date"][:10],
                    r["_file"]]
            rows.append(row)
        lines += [table(rows, header), ""]
        # the lecture's register / occupancy table, for today's GPU
        kern = {}
        for r in rs:
            k = r.get("kernel")
            if k:
                kern[(r["accel"], r["variant"], r.get("kernel_variant") or "—", k["name"])] = k
        if kern:
            lines += ["Kernel resources (CUDA attribute and occupancy APIs): registers and local memory per thread,",
                      "resident warps per SM at the launched block size.", ""]
            rows = [[a, v] + ([kv] if has_kv else []) + [n, k["registers"], k["local_bytes"], k["shared_bytes"],
                                                         k["block_threads"], f'{k["active_warps_per_sm"]}/{k["max_warps_per_sm"]}']
                    for (a, v, kv, n), k in sorted(kern.items())]
            lines += [table(rows, ["accel", "variant"] + (["kernel variant"] if has_kv else []) +
                            ["kernel", "registers", "local B", "shared B", "block", "warps/SM"]), ""]
        # the lecture's thread-mapping comparison, relative to ray-per-thread
        brute = [r for r in rs if r["accel"] == "brute" and r["device"] == "cuda" and r.get("mrays_per_s")]
        base = {(r["scene"], r["ray_kind"]): r["mrays_per_s"] for r in brute if r["variant"] == "ray-per-thread"}
        if brute and base:
            lines += ["Brute-force thread mappings relative to *own ray, own triangle loop* (the lecture measured",
                      "100% / 130% / 40–50% on its GPU):", ""]
            rows = [[r["scene"], r["ray_kind"], r["variant"], f'{100.0 * r["mrays_per_s"] / base[(r["scene"], r["ray_kind"])]:.0f}%']
                    for r in brute if (r["scene"], r["ray_kind"]) in base]
            lines += [table(rows, ["scene", "rays", "mapping", "relative"]), ""]
    return lines


def peer_rows(recs):
    """One row per peer measurement: the peer's fastest configuration beside cutrace's CPU (same
    card, same rays) and cutrace's CUDA figure on the same rays."""
    rows = []
    for p in sorted(best_peer(recs), key=lambda r: (r["card"], r["scene"], kind_key(r["ray_kind"]), r["width"])):
        cpu = [r for r in recs if not is_peer(r) and r["device"] == "cpu" and r["card"] == p["card"]
               and r.get("mrays_per_s") and same_rays(r, p)]
        gpu = [r for r in recs if not is_peer(r) and r["device"] == "cuda" and r.get("mrays_per_s") and same_rays(r, p)]
        cpu_bvh = max((r for r in cpu if r["accel"] == "bvh"), key=lambda r: r["date"], default=None)
        cpu_best = max(cpu, key=lambda r: r["mrays_per_s"], default=None)
        # cutrace's fastest validated CUDA figure on the same rays (any structure, builder, kernel)
        gpu_bvh = max(gpu, key=lambda r: r["mrays_per_s"], default=None)
        rows.append({"peer": p, "cpu_bvh": cpu_bvh, "cpu_best": cpu_best, "gpu_bvh": gpu_bvh})
    return rows


def peer_section(recs):
    rows = peer_rows(recs)
    lines = ["## Peers: cutrace beside other engines on the same rays", "",
             "`cutrace bench --save-rays` writes the rays it measured and its answers in the raw formats of",
             "[raw_rays.md](raw_rays.md); a peer (`bench/peers/`, linking the system's engine, never its code) traces",
             "exactly those rays on the same cores and threads and is checked against cutrace's answers",
             "(agreement: both miss, or both hit with t within 1e-4 relative; shadow/ao: the same occlusion bit).",
             "`bench/peer_session.sh` runs it all; `bench/peers/stage.sh` stages the binaries with their libraries.",
             "The peer's fastest validated configuration is shown (query API, build quality); every configuration",
             "is in the CPU tables below. *cutrace ÷ peer* is cutrace's CPU BVH over the peer on the same card;",
             "*CUDA ÷ peer* is cutrace's fastest CUDA record on the same rays (its rays digest matches) over the peer.", ""]
    if not rows:
        return lines + ["No peer records yet: run `bench/peer_session.sh` (see bench/peers/stage.sh) and copy its",
                        "result files to `bench/results/`.", ""]
    out = []
    for x in rows:
        p, c, g = x["peer"], x["cpu_bvh"], x["gpu_bvh"]
        ratio = f'{c["mrays_per_s"] / p["mrays_per_s"]:.2f}×' if c else "—"
        gpu_ratio = f'{g["mrays_per_s"] / p["mrays_per_s"]:,.0f}×' if g else "—"
        digest = "digest" if g and g.get("rays_digest") and p.get("rays_digest") else ("view+size" if g else "—")
        out.append([p["scene"], p["ray_kind"], f'{p["width"]}×{p["height"]}', fmt(p["rays"]), card_short(p["card"]),
                    p["card"].rsplit(",", 1)[-1].strip(), p["accel"], p["variant"].split(" ", 1)[-1],
                    rate_str(p["mrays_per_s"]), rate_str(c["mrays_per_s"]) if c else "—", ratio,
                    fmt(p.get("build_ms"), 1), fmt(c.get("build_ms"), 1) if c else "—",
                    f'{100 * p["agreement"]:.3f}%' if p.get("agreement") is not None else "—",
                    f'{rate_str(g["mrays_per_s"])} ({variant_label(g)})' if g else "—", gpu_ratio, digest, p["commit"], p["_file"]])
    lines += [table(out, ["scene", "rays", "image", "count", "CPU", "threads", "peer", "peer config", "peer Mrays/s",
                          "cutrace CPU bvh Mrays/s", "cutrace ÷ peer", "peer build ms", "cutrace build ms",
                          "agreement", "cutrace CUDA best Mrays/s (structure · variant)", "CUDA ÷ peer", "CUDA rays matched by", "commit",
                          "file"]), ""]
    return lines


def cpu_traversal_section(recs):
    """cutrace's CPU bvh traversals on the same rays and card: the scalar reference (records without
    the cpu_traversal field predate the wide path and ran it) beside the wide SIMD path, and the
    fastest validated Embree configuration on those rays."""
    cpu = [r for r in recs if r["device"] == "cpu" and r["accel"] == "bvh" and r.get("mrays_per_s")]
    wide = [r for r in cpu if r.get("cpu_traversal", "scalar") != "scalar"]
    peers = best_peer(recs)
    rows = []
    for w in sorted(latest(wide, lambda r: (r["card"], r["scene"], r["ray_kind"], r["width"], r["height"])).values(),
                    key=lambda r: (r["card"], r["scene"], kind_key(r["ray_kind"]))):
        scalar = [r for r in cpu if r.get("cpu_traversal", "scalar") == "scalar" and r["card"] == w["card"] and same_rays(r, w)]
        s_rec = max(scalar, key=lambda r: r["date"], default=None)
        p = max((r for r in peers if r["card"] == w["card"] and same_rays(r, w)), key=lambda r: r["mrays_per_s"], default=None)
        isa = next((part.split(" ")[3] for part in w.get("build_details", "").split("; ") if part.startswith("CPU traversal: 8-wide")), "—")
        rows.append([w["scene"], w["ray_kind"], f'{w["width"]}×{w["height"]}', card_short(w["card"]),
                     w["card"].rsplit(",", 1)[-1].strip(), isa,
                     rate_str(s_rec["mrays_per_s"]) if s_rec else "—", rate_str(w["mrays_per_s"]),
                     f'{w["mrays_per_s"] / s_rec["mrays_per_s"]:.2f}×' if s_rec else "—",
                     fmt(s_rec.get("nodes_per_ray"), 1) if s_rec else "—", fmt(w.get("nodes_per_ray"), 1),
                     fmt(w.get("prims_per_ray"), 1),
                     f'{rate_str(p["mrays_per_s"])} ({p["variant"].split(" ", 1)[-1]})' if p else "—",
                     f'{w["mrays_per_s"] / p["mrays_per_s"]:.2f}×' if p else "—", w["commit"], w["_file"]])
    lines = ["## CPU traversal: scalar binary BVH vs the 8-wide SIMD BVH", "",
             "The CPU backend's `bvh` queries with `--cpu-traversal scalar` (bvh.h's one-ray binary traversal,",
             "the reference) and with the default wide path (accel/bvh_wide_cpu.h; the instruction set the",
             "record's build details name), on the same rays and card; Embree's fastest validated configuration on",
             "those rays where a peer record exists. Nodes per ray count binary nodes for the scalar path and",
             "8-wide nodes for the wide one; prims per ray are triangle tests (lanes holding a triangle).",
             "`SCALAR=1 bench/peer_session.sh BIN_DIR SCENES_DIR OUT_DIR` measures all three on a machine.",
             "The 2-core CI machine's records (`ci-machine-*`) were taken while other jobs shared its two cores",
             "(load average about 18): each figure there is a fraction of a core, varies by up to about 2× between",
             "runs, and 2 threads gained nothing over 1; compare rows of one run only.", ""]
    if not rows:
        return lines + ["No records with the wide CPU traversal yet.", ""]
    return lines + [table(rows, ["scene", "rays", "image", "CPU", "threads", "ISA", "scalar Mrays/s", "wide Mrays/s",
                                 "wide ÷ scalar", "scalar nodes/ray", "wide nodes/ray", "wide prims/ray",
                                 "Embree best Mrays/s", "wide ÷ Embree", "commit", "file"]), ""]


def cpu_time_section(recs):
    """cutrace's CPU bvh (wide path) beside Embree's fastest configuration, both by the CPU time of
    the process per run (cpu_mrays_per_s), on the same rays, card and thread count."""
    def threads_of(r):
        return r.get("threads") or int(r["card"].rsplit(",", 1)[-1].split()[0])
    cpu = [r for r in recs if not is_peer(r) and r["device"] == "cpu" and r["accel"] == "bvh"
           and r.get("cpu_traversal", "scalar") != "scalar" and r.get("cpu_mrays_per_s")]
    peers = [r for r in recs if is_peer(r) and r.get("cpu_mrays_per_s") and r.get("mrays_per_s")]
    rows = []
    for w in sorted(latest(cpu, lambda r: (r["card"], r["scene"], r["ray_kind"], r["width"], r["height"])).values(),
                    key=lambda r: (r["card"], r["scene"], kind_key(r["ray_kind"]))):
        same = [r for r in peers if r["card"] == w["card"] and threads_of(r) == threads_of(w) and same_rays(r, w)]
        p = max(same, key=lambda r: r["cpu_mrays_per_s"], default=None)
        p_build = min((r["build_ms"] for r in same), default=None)
        rows.append([w["scene"], w["ray_kind"], f'{w["width"]}×{w["height"]}', card_short(w["card"]), threads_of(w),
                     rate_str(w["cpu_mrays_per_s"]), rate_str(w["mrays_per_s"]), fmt(w.get("nodes_per_ray"), 1),
                     fmt(w.get("prims_per_ray"), 1),
                     f'{rate_str(p["cpu_mrays_per_s"])} ({p["variant"].split(" ", 1)[-1]})' if p else "—",
                     f'{w["cpu_mrays_per_s"] / p["cpu_mrays_per_s"]:.2f}×' if p else "—",
                     fmt(w["build_ms"], 0), fmt(p_build, 0) if p_build else "—", w["commit"], w["_file"]])
    lines = ["## CPU time: cutrace's CPU path vs Embree on a shared machine", "",
             "Rates by the CPU time the process used per run (`cpu_mrays_per_s`: rays over the median of",
             "the runs' process CPU time, all threads), which waiting for a core on a shared machine does not",
             "lower; the wall-time rate of the same runs beside it. cutrace: `cutrace bench --device cpu` with the",
             "default wide traversal of bvh; Embree: `embree_peer` on the very rays cutrace saved (`--save-rays`),",
             "its fastest configuration by CPU time (query API, build quality), same thread count. Build: cutrace's",
             "SAH build plus the wide conversion, and Embree's fastest build among its configurations.",
             "Where cutrace falls short: `perf record -e cpu-clock` profiles of the Dragon's rays on the 2-core",
             "machine put most of the traversal's samples on the first load of a leaf's triangle block (15-19%",
             "of the samples on one instruction) and of a node (6-9%), i.e. memory latency, and on the",
             "prefetches of the hit children, not on the box or triangle arithmetic (the machine has no",
             "hardware counters to split it further); nodes and triangle lanes per ray are in the table.",
             "The machine is shared: by CPU time too, rates vary by up to 2× between runs of the same",
             "binary, so pairs are run back to back and several sessions recorded (the table shows the newest",
             "cutrace record and the fastest Embree record on the same rays).", ""]
    if not rows:
        return lines + ["No records with CPU times yet.", ""]
    return lines + [table(rows, ["scene", "rays", "image", "CPU", "threads", "cutrace Mrays/s (CPU time)",
                                 "cutrace Mrays/s (wall)", "nodes/ray", "prims/ray", "Embree best Mrays/s (CPU time)",
                                 "cutrace ÷ Embree", "cutrace build ms", "Embree build ms", "commit", "file"]), ""]


# ---- the targets and the lecture's analyses, from the records ----------------------------

# (scene, ray kind) → floor in Mrays/s (H100, standard views at 1920×1080, best structure and variant);
# the Dragon's floors are 0.7× the Conference's.
TARGETS = {("conference", "primary"): 3000, ("conference", "shadow"): 3000, ("conference", "ao"): 3000,
           ("conference", "diffuse"): 1000, ("dragon", "primary"): 2100, ("dragon", "shadow"): 2100,
           ("dragon", "ao"): 2100, ("dragon", "diffuse"): 700}
GPU_BUILD_TARGET_MS = {"dragon": 5.0}


def variant_label(r):
    kv = r.get("kernel_variant") or r["variant"]
    return f"{accel_name(r)} · {kv}"


def h100_full(recs):
    return [r for r in recs if r["device"] == "cuda" and "H100" in r["card"] and r.get("mrays_per_s")
            and (r["width"], r["height"]) == (1920, 1080) and r["validation"] == "ok" and not is_peer(r)]


def analyses_section(recs):
    cuda = h100_full(recs)
    if not cuda:
        return []
    lines = ["## Targets (H100, standard views, 1920×1080)", "",
             "The best validated record per scene and ray kind, over every structure, builder and kernel",
             "organisation measured; *margin* is the rate over the floor.", ""]
    rows = []
    for (scene, kind), floor in TARGETS.items():
        cand = [r for r in cuda if r["scene"] == scene and r["ray_kind"] == kind]
        if not cand:
            rows.append([scene, kind, fmt(floor), "—", "—", "not measured", "—", "—"])
            continue
        b = max(cand, key=lambda r: r["mrays_per_s"])
        m = b["mrays_per_s"] / floor
        rows.append([scene, kind, fmt(floor), rate_str(b["mrays_per_s"]), variant_label(b),
                     "met" if m >= 1 else f"missed by {100 * (1 - m):.1f}%", f"{m:.2f}×", b["commit"]])
    for scene, ms in GPU_BUILD_TARGET_MS.items():
        builds = [r for r in recs if r["scene"] == scene and r.get("build_on_gpu") and "H100" in r["card"] and r.get("build_ms")]
        if builds:
            b = min(builds, key=lambda r: r["build_ms"])
            rows.append([scene, f"GPU build ({b.get('builder')})", f"≤ {ms} ms", f'{b["build_ms"]:.2f} ms', accel_name(b),
                         "met" if b["build_ms"] <= ms else f"missed by {100 * (b['build_ms'] / ms - 1):.0f}%",
                         f'{ms / b["build_ms"]:.2f}×', b["commit"]])
        else:
            rows.append([scene, "GPU build", f"≤ {ms} ms", "—", "—", "not measured", "—", "—"])
    lines += [table(rows, ["scene", "rays", "floor Mrays/s", "best Mrays/s", "structure · variant", "", "margin", "commit"]), ""]

    # kernel organisations on the same rays
    org = latest([r for r in cuda if r.get("kernel_variant") in ("megakernel", "persistent", "wavefront")],
                 lambda r: (r["scene"], accel_name(r), r["ray_kind"], r["kernel_variant"]))
    keys = sorted({(k[0], k[1], k[2]) for k in org}, key=lambda k: (k[0], accel_key(k[1].split("/")[0]), k[1], kind_key(k[2])))
    rows = []
    for sc, ac, kind in keys:
        base = org.get((sc, ac, kind, "megakernel"))
        if not base:
            continue
        cells = []
        for kv in ("megakernel", "persistent", "wavefront"):
            r = org.get((sc, ac, kind, kv))
            cells.append(f'{rate_str(r["mrays_per_s"])} ({100 * r["mrays_per_s"] / base["mrays_per_s"]:.0f}%)' if r else "—")
        if cells[1] == "—" and cells[2] == "—":
            continue
        rows.append([sc, ac, kind] + cells)
    if rows:
        lines += ["## Kernel organisations (the lecture's ray tracer architecture)", "",
                  "Mrays/s on the same rays, and relative to the megakernel (one thread per ray, traversal and",
                  "intersection in one kernel). *persistent*: a grid that fills the GPU once, each warp fetching 32",
                  "rays at a time (Aila & Laine 2009); *wavefront*: traversal and intersection kernels with ray queues",
                  "between them, each ray's stack in global memory (bvh only).", ""]
        lines += [table(rows, ["scene", "structure", "rays", "megakernel", "persistent", "wavefront"]), ""]
        lines += ["Why, as far as these runs show: the wavefront pays, per leaf a ray reaches, two kernel",
                  "launches' worth of queue traffic and a round trip of the ray's state (resume node, stack",
                  "entries, running hit) through global memory, while one traversal step between leaves is only",
                  "a few box tests — so it loses most where rays visit many leaves (shadow and ao rays on the",
                  "Dragon). Its kernels need few registers (full occupancy) but occupancy is not what limits the",
                  "megakernel here. Persistent threads win where the per-ray work is most uneven and the",
                  "megakernel's occupancy is lowest (the two-level grid, ~100 registers: the largest gains), and",
                  "lose a little where the hardware block scheduler already balances short, uniform rays",
                  "(Conference shadow rays). A build of the persistent kernels with launch bounds forcing 48",
                  "resident warps per SM was slower on every BVH ray kind (spills), see",
                  "`bench/results/experiments/`.", ""]

    # where the time goes: traversal vs intersection
    sh = latest([r for r in cuda if r.get("intersect_share") is not None and r.get("kernel_variant") in (None, "megakernel")
                 and r["scene"] in ("conference", "dragon")],
                lambda r: (r["scene"], accel_name(r), r["ray_kind"]))
    if sh:
        accels = sorted({k[1] for k in sh}, key=lambda a: (accel_key(a.split("/")[0]), a))
        rows = []
        for sc in sorted({k[0] for k in sh}):
            for ac in accels:
                cells = [sh.get((sc, ac, k)) for k in KINDS]
                if not any(cells):
                    continue
                rows.append([sc, ac] + [f'{100 * (1 - c["intersect_share"]):.0f}% / {100 * c["intersect_share"]:.0f}%' if c else "—"
                                        for c in cells])
        lines += ["## Where the time goes: traversal vs intersection (the lecture's 281K and 1.5M charts)", "",
                  "Share of each ray's SM cycles (clock64 in the statistics pass of the megakernel) spent outside /",
                  "inside leaf calls, summed over all rays: *traversal / intersection*. The lecture asked the same",
                  "question (\"где узкое место?\") of its kd-tree on the Conference Room (281K triangles) and a",
                  "1.5M-triangle scene of chairs, with traversal/intersection pie charts (its text gives no figures).", ""]
        lines += [table(rows, ["scene", "structure"] + [f"{k}: trav / isect" for k in KINDS]), ""]

    # BVH builders
    bl = latest([r for r in cuda if r.get("builder") and r["accel"] == "bvh" and r["ray_kind"] == "primary"
                 and r.get("kernel_variant") in (None, "megakernel")],
                lambda r: (r["scene"], r["builder"]))
    if len(bl) > 1:
        rows = [[sc, b, "GPU" if r.get("build_on_gpu") else "host", fmt(r.get("build_ms"), 2), fmt(r.get("sah_cost"), 1),
                 rate_str(r["mrays_per_s"]), r["commit"]]
                for (sc, b), r in sorted(bl.items())]
        lines += ["## BVH builders: host binned SAH vs LBVH and PLOC", "",
                  "Build time (GPU builds: CUDA events around the build kernels; host: wall time on the device host's",
                  "16 cores), SAH cost of the tree, and primary-ray rate with the stack traversal.", ""]
        lines += [table(rows, ["scene", "builder", "built on", "build ms", "SAH cost", "primary Mrays/s", "commit"]), ""]
    return lines


# ---- round two (issue 11): cutrace against the GPU peers, goal 2× the best peer ----------------

PEERS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers", "gpu_peers_h100.json")
ROUND_TWO_START = "2026-12-18"  # records dated before it are round one's


def round_two_section(recs):
    if not os.path.exists(PEERS_FILE):
        return []
    with open(PEERS_FILE) as f:
        peers = json.load(f)
    lines = []
    for card in ("H100", "H200"):
        cuda = [r for r in recs if r["device"] == "cuda" and card in r["card"] and r.get("mrays_per_s")
                and (r["width"], r["height"]) == (1920, 1080) and r["validation"] == "ok" and not is_peer(r)]
        if not cuda:
            continue
        rows = []
        for scene in ("conference", "sponza", "dragon"):
            for kind in KINDS:
                cand = [r for r in cuda if r["scene"] == scene and r["ray_kind"] == kind]
                new = [r for r in cand if r.get("date", "") >= ROUND_TWO_START]
                old = [r for r in cand if r.get("date", "") < ROUND_TWO_START]
                best_new = max(new, key=lambda r: r["mrays_per_s"]) if new else None
                best_old = max(old, key=lambda r: r["mrays_per_s"]) if old else None
                pk = peers["peers"].get(scene, {}).get(kind)
                if pk:
                    peer_name, peer_rate = max(pk.items(), key=lambda kv: kv[1])
                    goal, basis = 2 * peer_rate, f"2× {peer_name} {fmt(peer_rate, 0)}"
                elif best_old:
                    goal, basis = 2 * best_old["mrays_per_s"], f"2× round one {rate_str(best_old['mrays_per_s'])}"
                else:
                    goal, basis = None, "round one not measured"
                if not best_new:
                    rows.append([scene, kind, basis, "—", "—", "not measured", "—", "—"])
                    continue
                rate = best_new["mrays_per_s"]
                vs_peer = f"{rate / peer_rate:.2f}×" if pk else "—"
                verdict = "—" if goal is None else ("met" if rate >= goal else f"missed by {100 * (1 - rate / goal):.0f}%")
                order = best_new.get("ray_order", "rows")
                rows.append([scene, kind, basis, rate_str(rate), variant_label(best_new) + (" · tiles" if order == "tiles" else ""),
                             vs_peer, verdict, best_new["commit"]])
        lines += [f"## Round two on the {card}: cutrace against the fastest GPU peer (goal: 2×)", "",
                  "Best validated record of this round per view and kind; peers as measured on the H100 and given in",
                  "issue 11 (`bench/peers/gpu_peers_h100.json`; OptiX 9.0 software traversal, cuBQL SAH, Warp). AO",
                  "and diffuse have no peer figures: their goal is 2× round one's best record."
                  + (" The peer figures are H100 figures: an H200 ratio compares across cards." if card == "H200" else ""), ""]
        lines += [table(rows, ["scene", "rays", "goal", "best Mrays/s", "structure · variant", "vs best peer", "goal", "commit"]), ""]
    return lines


# ---- plots ----------------------------------------------------------------------------------

def distributed_section(folder):
    """Scaling of cutrace.distributed (bench/distributed_scaling.py; records in <results>/distributed/)."""
    recs = load(os.path.join(folder, "distributed"))
    if not recs:
        return []
    lines = ["## Distributed: frames/s and rays/s against Ray workers", "",
             "`bench/distributed_scaling.py`: a local Ray cluster, workers of one CPU thread each (or one per GPU),",
             "the scene loaded once per worker; `single_process` is the same work in one process without Ray, one",
             "thread (`single_process_frame`: the tiled frame rendered whole; `single_process_tiles`: its tiles one",
             "by one). `tiles` renders one frame as crop windows (path tracer) spread over the workers.",
             "`task_overhead` traces one ray per task: the time per task is Ray's round trip plus cutrace's call.",
             "`in cutrace`: the workers' seconds inside cutrace over workers × wall-clock seconds. Each run's",
             "machine, commit and date are in its rows, with the machine's 1-minute load average: on a shared",
             "machine (load far above its cores) rates vary by up to 2x from run to run.", ""]
    rows = []
    for r in recs:
        rate = r.get("rate")
        notes = []
        if "ms_per_task" in r:
            notes.append(f"{r['ms_per_task']:.2f} ms/task")
        if "tiles" in r:
            notes.append(f"{r['tile_frame']} in {r['tiles']} tiles of {r['tile']} px, {r['spp']} spp")
        if r.get("task_seconds") and r["workers"] and r["kind"] != "task_overhead":
            notes.append(f"{100 * r['task_seconds'] / (r['seconds'] * r['workers']):.0f}% in cutrace")
        extra = "; ".join(notes)
        rows.append([r["date"][:10], r["commit"], r["host"], f"{r['cores']}", r["device"], r["scene"], r["kind"],
                     str(r["workers"]), str(r["items"]), f"{r['seconds']:.3f}",
                     "" if rate is None else (f"{rate:.3g}"), extra, str(r.get("loadavg_1min", ""))])
    lines += [table(rows, ["date", "commit", "host", "cores", "device", "scene", "kind", "workers", "items", "s",
                          "items/s", "", "load"])]
    return lines + [""]


def save(fig, path, tight=True):
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def plot_rates(recs, path):
    """(a) Mrays/s by structure and ray kind per scene, grouped bars (CUDA, newest record each)."""
    cuda = [r for r in recs if r["device"] == "cuda" and r.get("mrays_per_s") and r["accel"] != "brute"]
    if not cuda:
        return None
    def kv(r):  # records before the kernel axis called the megakernel "thread-per-ray"
        k = r.get("kernel_variant") or r["variant"]
        return "megakernel" if k == "thread-per-ray" else k
    pick = latest(cuda, lambda r: (r["scene"], accel_name(r), kv(r), r["ray_kind"]))
    scenes = sorted({k[0] for k in pick})
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.5 * len(scenes), 4.2), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        series = sorted({(k[1], k[2]) for k in pick if k[0] == scene}, key=lambda s: (accel_key(s[0]), s[1]))
        kinds = sorted({k[3] for k in pick if k[0] == scene}, key=kind_key)
        w = 0.8 / max(1, len(series))
        colors = plt.get_cmap("tab20")
        for i, (accel, var) in enumerate(series):
            ys = [pick.get((scene, accel, var, k), {}).get("mrays_per_s", 0) for k in kinds]
            label = accel if var == "megakernel" else f"{accel} ({var})"
            ax.bar([x + (i - (len(series) - 1) / 2) * w for x in range(len(kinds))], ys, w, label=label,
                   color=colors(i % 20))
        ax.set_xticks(range(len(kinds)), kinds)
        ax.set_yscale("log")
        ax.set_ylabel("Mrays/s (log)")
        card = card_short(next(r["card"] for r in pick.values() if r["scene"] == scene))
        ax.set_title(f"{scene} — {card}")
        ax.grid(axis="y", which="both", alpha=0.3)
    legend = {}
    for ax in axes[0]:
        for h, l in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(l, h)
    ncol = min(5, len(legend))
    fig.legend(list(legend.values()), list(legend.keys()), loc="lower center", ncol=ncol, fontsize=8)
    fig.tight_layout(rect=(0, 0.02 + 0.06 * -(-len(legend) // ncol), 1, 1))
    save(fig, path, tight=False)
    return "Rays per second by structure and ray kind (CUDA, 1920×1080 standard views)"


def plot_shares(recs, path):
    """(b) Traversal vs intersection share per structure, conference and dragon. The measured
    share of trace time (`intersect_share`) when records carry it, else the work share: primitives
    tested vs nodes visited per ray (a count, not a time)."""
    # statistics passes always run the megakernel: one bar per structure (SAH build), not per organisation
    pool = [r for r in recs if r["scene"] in ("conference", "dragon") and r["accel"] not in ("brute",) and not is_peer(r)
            and r.get("kernel_variant") in (None, "megakernel") and r.get("builder") in (None, "sah")]
    timed = [r for r in pool if r.get("intersect_share") is not None]
    measured = bool(timed)
    use = timed if measured else [r for r in pool if r.get("nodes_per_ray") is not None and r.get("prims_per_ray") is not None]
    if not use:
        return None
    pick = latest(use, lambda r: (r["scene"], r["accel"], r["ray_kind"], r.get("kernel_variant") or ""))
    scenes = sorted({k[0] for k in pick})
    rows = max(sum(1 for k in pick if k[0] == s) for s in scenes)
    fig, axes = plt.subplots(1, len(scenes), figsize=(6.5 * len(scenes), 1.5 + 0.2 * rows), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        keys = sorted((k for k in pick if k[0] == scene), key=lambda k: (accel_key(k[1]), k[3], kind_key(k[2])), reverse=True)
        shares = []
        for k in keys:
            r = pick[k]
            if measured:
                shares.append(r["intersect_share"])
            else:
                n, p = r["nodes_per_ray"], r["prims_per_ray"]
                shares.append(p / (n + p) if n + p > 0 else 0.0)
        ys = range(len(keys))
        ax.barh(ys, [1 - s for s in shares], color="tab:blue", label="traversal (nodes / cells)")
        ax.barh(ys, shares, left=[1 - s for s in shares], color="tab:orange", label="intersection (primitives)")
        ax.set_yticks(list(ys), [" · ".join(x for x in (k[1], k[3], k[2]) if x) for k in keys], fontsize=8)
        ax.set_xlim(0, 1)
        ax.set_xlabel("share of trace time" if measured else "work share: prims tested ÷ (nodes visited + prims tested) per ray")
        ax.set_title(scene)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=8)
    fig.suptitle("Traversal vs intersection" + ("" if measured else " — work share (counts per ray, not time)"))
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    save(fig, path, tight=False)
    return ("Traversal vs intersection share of trace time per structure" if measured else
            "Traversal vs intersection per structure — work share (primitives tested vs nodes visited per ray; "
            "no record carries a measured `intersect_share` yet)")


def plot_build(recs, path):
    """(c) Build time vs triangles per structure, log-log (the newest record per structure, scene
    and run). Colour: structure; line: the run's device (a CUDA run's build includes the upload)."""
    use = [r for r in recs if r.get("build_ms") and r.get("triangles") and r["accel"] != "brute"]
    if not use:
        return None

    def series(r):
        return f'embree ({r.get("build_quality", "?")})' if is_peer(r) else r["accel"]
    pick = latest(use, lambda r: (series(r), r["triangles"], r["card"], r["device"]))
    names = sorted({k[0] for k in pick}, key=lambda s: (accel_key(s.split(" ")[0]), s))
    runs = sorted({(k[2], k[3]) for k in pick}, key=lambda h: (h[1], h[0]))
    colors = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(8, 5.2))
    for si, name in enumerate(names):
        for hi, (card, dev) in enumerate(runs):
            pts = sorted((k[1], pick[k]["build_ms"]) for k in pick if k[0] == name and k[2] == card and k[3] == dev)
            if not pts:
                continue
            where = f"CUDA run on {card_short(card)} host" if dev == "cuda" else card
            ax.plot([p[0] for p in pts], [p[1] for p in pts], color=colors(si % 10), marker="os^Dv"[hi % 5],
                    linestyle="--" if dev == "cuda" else "-", label=f"{name} — {where}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("triangles")
    ax.set_ylabel("build ms")
    ax.grid(which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_title("Build time vs triangles (built on the host CPU; dashed: CUDA runs, build + upload)", fontsize=10)
    save(fig, path)
    return "Build time vs triangles per structure (log-log)"


def plot_peers(recs, path):
    """(d) cutrace CPU vs the peer vs cutrace CUDA on the same rays."""
    rows = peer_rows(recs)
    if not rows:
        return None
    groups = sorted({(x["peer"]["card"], x["peer"]["width"], x["peer"]["height"]) for x in rows})
    scenes = sorted({x["peer"]["scene"] for x in rows})
    fig, axes = plt.subplots(len(groups), len(scenes), figsize=(6 * len(scenes), 4 * len(groups)), squeeze=False)
    for gi, (card, w, h) in enumerate(groups):
        for si, scene in enumerate(scenes):
            ax = axes[gi][si]
            rs = sorted((x for x in rows if x["peer"]["scene"] == scene and (x["peer"]["card"], x["peer"]["width"], x["peer"]["height"]) == (card, w, h)),
                        key=lambda x: kind_key(x["peer"]["ray_kind"]))
            kinds = [x["peer"]["ray_kind"] for x in rs]
            bars = [("cutrace CPU bvh", [x["cpu_bvh"]["mrays_per_s"] if x["cpu_bvh"] else 0 for x in rs]),
                    (f'{rs[0]["peer"]["accel"] if rs else "peer"} (fastest config)', [x["peer"]["mrays_per_s"] for x in rs]),
                    ("cutrace CUDA (fastest structure)", [x["gpu_bvh"]["mrays_per_s"] if x["gpu_bvh"] else 0 for x in rs])]
            bw = 0.27
            for i, (label, ys) in enumerate(bars):
                ax.bar([k + (i - 1) * bw for k in range(len(kinds))], ys, bw, label=label)
            ax.set_xticks(range(len(kinds)), kinds)
            ax.set_yscale("log")
            ax.set_ylabel("Mrays/s (log)")
            ax.set_title(f"{scene} {w}×{h} — {card}", fontsize=9)
            ax.grid(axis="y", which="both", alpha=0.3)
            ax.legend(fontsize=7)
    save(fig, path)
    return "cutrace CPU vs Embree vs cutrace CUDA on the same rays"


def render_section(renders):
    """Path-tracing records (`cutrace render --record`): samples/s and rays/s per pipeline."""
    if not renders:
        return []
    lines = ["## Path tracing (`cutrace render --record`)", "",
             "Every extension, shadow and alpha re-trace ray counted; rates over the render time (kernel time",
             "on the GPU, wall time of the sample loop on the CPU). The latest record per card, scene, size,",
             "depth and pipeline.", ""]
    last = latest(renders, lambda r: (r["card"], r["scene"], r["width"], r["height"], r["max_depth"], r["integrator"],
                                      r["pipeline"], r["accel"]))
    rows = []
    for r in sorted(last.values(), key=lambda r: (r["card"], r["scene"], r["width"], r["pipeline"])):
        rows.append([r["scene"], f'{r["width"]}×{r["height"]}', r["spp"], r["max_depth"], r["accel"], r["pipeline"],
                     card_short(r["card"]), fmt(r["samples_per_s"] / 1e6, 3), rate_str(r["mrays_per_s"]),
                     fmt(r["rays"]), r["commit"], r["date"][:10], r["_file"]])
    lines.append(table(rows, ["scene", "image", "spp", "depth", "accel", "pipeline", "card", "Msamples/s", "Mrays/s",
                              "rays", "commit", "date", "file"]))
    return lines + [""]


def instances_section(instanced, recs):
    """Instanced scenes (`cutrace bench --instances N`) beside the same mesh traced alone."""
    if not instanced:
        return []
    out = ["## Instanced scenes", "",
           "`cutrace bench --instances N` (docs/instancing.md): the view's mesh as N instances on a grid with",
           "random rotations and scales, primary rays from the grid's default camera, validated against the",
           "CPU's scalar instanced BVH; beside it the mesh alone (its own view) on the same card and commit.", "",
           "| scene | instances | effective triangles | accel | device | card | Mrays/s | alone Mrays/s | ratio | accel bytes | alone bytes | ratio | hits | commit |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in instanced:
        alone = [x for x in recs if x.get("query", "rays") == "rays" and x.get("scene") == r.get("scene") and
                 x.get("accel") == r.get("accel") and x.get("card") == r.get("card") and x.get("commit") == r.get("commit")
                 and x.get("ray_kind") == "primary" and x.get("width") == r.get("width") and x.get("height") == r.get("height")
                 and x.get("mrays_per_s")]
        a = alone[0] if alone else None
        rate, arate = r.get("mrays_per_s"), a.get("mrays_per_s") if a else None
        ratio = f"{rate / arate:.2f}" if rate and arate else "—"
        bratio = f"{r['accel_bytes'] / a['accel_bytes']:.3f}" if a else "—"
        out.append(f"| {r['scene']} | {r['instances']:,} | {r['effective_triangles']:,} | {accel_name(r)} | {r['device']} | "
                   f"{r['card']} | {rate_str(rate)} | {rate_str(arate)} | {ratio} | {fmt(r['accel_bytes'])} | "
                   f"{fmt(a['accel_bytes']) if a else '—'} | {bratio} | {fmt(r.get('hits'))} | {r.get('commit')} |")
    return out + [""]


def instance_updates_section(updates):
    """`cutrace bench --query instance-update --instances N`: Tracer::update_instances timed."""
    if not updates:
        return []
    out = ["## Moving instances", "",
           "`cutrace bench --query instance-update --instances N` (docs/instancing.md): every instance moved,",
           "alternating between two placements, `Tracer::update_instances` timed (the top level rebuilt; on",
           "CUDA with its upload); the last placement's primary hits validated against the CPU's scalar",
           "instanced BVH.", "",
           "| scene | instances | accel | device | card | median ms | min ms | validation | commit |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in updates:
        out.append(f"| {r['scene']} | {r['instances']:,} | {r['accel']} | {r['device']} | {r['card']} | "
                   f"{r['ms_median']:.3f} | {r['ms_min']:.3f} | {r['validation']} | {r.get('commit')} |")
    return out + [""]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--results", default="bench/results")
    ap.add_argument("--out", default="docs/benchmarks.md")
    ap.add_argument("--images", default=None, help="folder for the PNGs (default: images/ beside --out)")
    a = ap.parse_args()
    recs = load(a.results)
    updates = [r for r in recs if r.get("query") == "instance-update"]
    renders = [r for r in recs if r.get("record") == "render"]  # cutrace render --record: their own table
    recs = [r for r in recs if r.get("record") != "render"]
    instanced = [r for r in recs if r.get("instances") and r.get("query", "rays") == "rays"]  # their own table: not the mesh's rates
    recs = [r for r in recs if not r.get("instances")]
    images = a.images or os.path.join(os.path.dirname(a.out) or ".", "images")
    lines = ["# Benchmarks", "",
             "Generated by `bench/report.py` from the result files in `bench/results/` (each written by",
             "`cutrace bench` or a peer in `bench/peers/`; every record carries the card, commit, date and its",
             "validation: cutrace's against the CPU brute force, a peer's against cutrace's answers to the same",
             "rays). Rays/s is rays traced over the median kernel time (CUDA events) or the median CPU trace time;",
             "a record that failed validation shows no rate. Rays and hits can be saved and replayed in other",
             "engines: [raw_rays.md](raw_rays.md).", ""]
    plots = []
    if plt is None:
        print("report.py: matplotlib is not installed: writing the tables only, no plots "
              "(pip install matplotlib, or scripts/install.sh)")
    else:
        os.makedirs(images, exist_ok=True)
        for name, fn in [("bench_rates.png", plot_rates), ("bench_shares.png", plot_shares),
                         ("bench_build.png", plot_build), ("bench_peers.png", plot_peers)]:
            path = os.path.join(images, name)
            title = fn(recs, path)
            if title:
                plots.append((title, os.path.relpath(path, os.path.dirname(a.out) or ".")))
    if plots:
        lines += ["## Plots", ""]
        for title, rel in plots:
            lines += [f"**{title}**", "", f"![{title}]({rel})", ""]
    lines += round_two_section(recs)
    lines += analyses_section(recs)
    lines += peer_section(recs)
    lines += cpu_time_section(recs)
    lines += cpu_traversal_section(recs)
    lines += device_tables(recs)
    lines += instances_section(instanced, recs)
    lines += instance_updates_section(updates)
    lines += render_section(renders)
    lines += distributed_section(a.results)
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, a.out)
    print(f"wrote {a.out} from {len(recs)} records" + (f" and {len(plots)} plots in {images}" if plots else ""))


if __name__ == "__main__":
    main()
