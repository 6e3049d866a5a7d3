#!/usr/bin/env python3
"""spectramap calibrate vs OpenCV on the very same images, side by side.

OpenCV: findCirclesGrid with a SimpleBlobDetector tuned per camera (small minArea for the
160x120 thermal camera, both polarities tried), calibrateCamera (k1 k2 p1 p2 k3), and
stereoCalibrate (intrinsics fixed, RGB first) for cam_from_rgb. spectramap: the
`spectramap calibrate` binary on the same folders. Errors are against the simulator's ground
truth (`DIR/gt/rig.json`). With --discocal it also compares detection on the 24 real thermal
images of /work/shared/data/discocal_circle_grid/tir (4x3 symmetric grid).

    pip install opencv-python-headless numpy
    cargo build --release -p mapping
    cargo run --release -p sensors --example calib_views -- /tmp/simcal 25 1
    python3 bench/calib_vs_opencv.py --sim /tmp/simcal --spectramap $CARGO_TARGET_DIR/release/spectramap \
        --discocal /work/shared/data/discocal_circle_grid/tir \
        --centres $CARGO_TARGET_DIR/release/examples/detect_vs_truth   # optional, needs
                                           # cargo build --release -p calib --example detect_vs_truth

Each set gets one table with four columns: both tools on all their views, and both on only the
views both detect (per camera; spectramap is run again on a copy of the set holding just those).
With several sets (`--sim /tmp/simcal1 /tmp/simcal2 ...`, e.g. `calib_views DIR 25 SEED` for seeds
1-4) it then prints each metric's mean and standard deviation over the sets and the paired
difference spectramap - OpenCV, judged "worse"/"better" only beyond that difference's sd.
With --same-solver (and --centres) it also fits cv2.calibrateCamera to spectramap's, OpenCV's
and the true centres of the views both detect, so an RMS gap can be told apart into the solver
and the centres (how much of each tool's centre error the camera model absorbs into its
parameters, and how much it leaves as RMS).
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

CAMS = ["rgb", "thermal", "uv"]


def object_points(board):
    per_row, rows = board["pattern_size"]
    s = board["spacing_m"]
    pts = []
    for i in range(rows):
        for j in range(per_row):
            x = (2 * j + i % 2) * s if board["pattern"] == "asymmetric_circles" else j * s
            pts.append((x, i * s, 0.0))
    return np.array(pts, np.float32)


def to8(img):
    img = img.astype(np.float64)
    lo, hi = img.min(), img.max()
    return np.zeros(img.shape, np.uint8) if hi <= lo else ((img - lo) * 255.0 / (hi - lo)).astype(np.uint8)


def detector(shape, dark):
    p = cv2.SimpleBlobDetector_Params()
    small = max(shape) <= 200
    p.minThreshold, p.maxThreshold, p.thresholdStep = 5, 250, 5
    p.minRepeatability = 2
    p.minDistBetweenBlobs = 2 if small else 5
    p.filterByColor, p.blobColor = True, 0 if dark else 255
    p.filterByArea, p.minArea, p.maxArea = True, (3 if small else 15), shape[0] * shape[1] / 20
    p.filterByCircularity, p.minCircularity = True, 0.5
    p.filterByConvexity, p.minConvexity = True, 0.8
    p.filterByInertia, p.minInertiaRatio = True, 0.1
    return cv2.SimpleBlobDetector_create(p)


def find_grid(img8, board):
    size = tuple(board["pattern_size"])
    flags = cv2.CALIB_CB_ASYMMETRIC_GRID if board["pattern"] == "asymmetric_circles" else cv2.CALIB_CB_SYMMETRIC_GRID
    for dark in (True, False):
        det = detector(img8.shape, dark)
        for extra in (0, cv2.CALIB_CB_CLUSTERING):
            ok, centres = cv2.findCirclesGrid(img8, size, flags=flags | extra, blobDetector=det)
            if ok:
                return centres.reshape(-1, 2)
    return None


def read(path):
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise SystemExit(f"{path}: unreadable")
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    return to8(img) if img.dtype != np.uint8 else img


def rot_err_deg(r_est, r_gt):
    c = (np.trace(r_est.T @ r_gt) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def opencv_detect(sim, board):
    """Per camera: {stem: centres} of the views OpenCV's findCirclesGrid orders, the detection
    rate, and the image size."""
    found, sizes, rates = {}, {}, {}
    for cam in CAMS:
        d = os.path.join(sim, "calib", cam)
        files = sorted(f for f in os.listdir(d) if f.endswith(".png"))
        found[cam] = {}
        for f in files:
            img = read(os.path.join(d, f))
            sizes[cam] = (img.shape[1], img.shape[0])
            c = find_grid(img, board)
            if c is not None:
                found[cam][os.path.splitext(f)[0]] = c.astype(np.float32)
        rates[cam] = len(found[cam]) / max(1, len(files))
    return found, sizes, rates


def opencv_calibrate(board, found, sizes, rates):
    """calibrateCamera per camera on the views in `found`, stereoCalibrate (intrinsics fixed, RGB
    first) on the views both RGB and the camera have in `found`."""
    obj = object_points(board)
    res = {}
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    for cam in CAMS:
        stems = sorted(found[cam])
        if len(stems) < 4:
            res[cam] = dict(rate=rates[cam], found=found[cam], views=len(stems))
            continue
        rms, k, dist, _, _ = cv2.calibrateCamera([obj] * len(stems), [found[cam][s] for s in stems], sizes[cam], None, None, criteria=crit)
        res[cam] = dict(rate=rates[cam], rms=rms, K=k, D=dist.ravel(), found=found[cam], views=len(stems))
    for cam in ("thermal", "uv"):
        if "K" not in res.get(cam, {}) or "K" not in res.get("rgb", {}):
            continue
        shared = sorted(set(found["rgb"]) & set(found[cam]))
        if len(shared) < 3:
            continue
        out = cv2.stereoCalibrate([obj] * len(shared), [found["rgb"][s] for s in shared], [found[cam][s] for s in shared],
                                  res["rgb"]["K"], res["rgb"]["D"], res[cam]["K"], res[cam]["D"], sizes["rgb"],
                                  flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
        res[cam]["R"], res[cam]["T"] = out[5], out[6].ravel()
    return res


def opencv_side(sim, board):
    found, sizes, rates = opencv_detect(sim, board)
    return opencv_calibrate(board, found, sizes, rates), (found, sizes, rates)


def child_cpu():
    """User + system CPU seconds of the finished child processes (all their threads)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def spectramap_side(sim, exe):
    tmp = tempfile.mkdtemp()
    out, rep = os.path.join(tmp, "rig.json"), os.path.join(tmp, "report")
    cmd = [exe, "--quiet", "calibrate", "--board", os.path.join(sim, "calib", "board.json")]
    for cam in CAMS:
        cmd += [f"--{cam}", os.path.join(sim, "calib", cam)]
    cmd += ["--out", out, "--report", rep]
    t0, c0 = time.time(), child_cpu()
    subprocess.run(cmd, check=True)
    secs, cpu = time.time() - t0, child_cpu() - c0
    rig = json.load(open(out))
    report = json.load(open(os.path.join(rep, "report.json")))
    res = {}
    for c in report["cameras"]:
        cam = c["camera"]
        j = rig["cameras"][cam]
        k = np.array([[j["fx"], 0, j["cx"]], [0, j["fy"], j["cy"]], [0, 0, 1]])
        r = dict(rate=c["detected"] / max(1, c["images"]), rms=c["rms_px"], K=k, views=c["used"],
                 detected={v["stem"] for v in c["views"] if v["detected"]})
        if "cam_from_rgb" in j:
            m = np.array(j["cam_from_rgb"])
            r["R"], r["T"] = m[:3, :3], m[:3, 3]
        res[cam] = r
    return res, secs, cpu


def common_sim(sim, sm, cv_found):
    """A copy of the set (symlinks) holding, per camera, only the views both tools detect."""
    tmp = tempfile.mkdtemp()
    os.makedirs(os.path.join(tmp, "gt"))
    os.symlink(os.path.join(os.path.abspath(sim), "gt", "rig.json"), os.path.join(tmp, "gt", "rig.json"))
    os.makedirs(os.path.join(tmp, "calib"))
    os.symlink(os.path.join(os.path.abspath(sim), "calib", "board.json"), os.path.join(tmp, "calib", "board.json"))
    common = {}
    for cam in CAMS:
        os.makedirs(os.path.join(tmp, "calib", cam))
        common[cam] = sorted(sm.get(cam, {}).get("detected", set()) & set(cv_found[cam]))
        for stem in common[cam]:
            os.symlink(os.path.join(os.path.abspath(sim), "calib", cam, stem + ".png"), os.path.join(tmp, "calib", cam, stem + ".png"))
    return tmp, common


def errors(r, gt_cam):
    e = dict(rate=r.get("rate"), rms=r.get("rms"), views=r.get("views"))
    if "K" in r:
        k = r["K"]
        e["focal"] = 100 * max(abs(k[0, 0] - gt_cam["fx"]) / gt_cam["fx"], abs(k[1, 1] - gt_cam["fy"]) / gt_cam["fy"])
        e["pp"] = float(np.hypot(k[0, 2] - gt_cam["cx"], k[1, 2] - gt_cam["cy"]))
    if "R" in r and "cam_from_rgb" in gt_cam:
        m = np.array(gt_cam["cam_from_rgb"])
        e["t"] = 1000 * float(np.linalg.norm(np.asarray(r["T"]) - m[:3, 3]))
        e["R"] = rot_err_deg(np.asarray(r["R"]), m[:3, :3])
    return e


def fmt(v, p):
    return "-" if v is None else f"{v:.{p}f}"


def discocal(folder, exe):
    board = {"pattern": "symmetric_circles", "pattern_size": [4, 3], "spacing_m": 0.09, "hole_diameter_m": 0.06}
    files = sorted(f for f in os.listdir(folder) if f.endswith(".png"))
    cv_ok = sum(find_grid(read(os.path.join(folder, f)), board) is not None for f in files)
    tmp = tempfile.mkdtemp()
    bj = os.path.join(tmp, "board.json")
    json.dump(board, open(bj, "w"))
    subprocess.run([exe, "--quiet", "calibrate", "--board", bj, "--thermal", folder, "--out", os.path.join(tmp, "k.json"),
                    "--report", os.path.join(tmp, "rep")], check=True)
    rep = json.load(open(os.path.join(tmp, "rep", "report.json")))["cameras"][0]
    return len(files), cv_ok, rep["detected"], rep["rms_px"]


def centres_vs_truth(sim, exe, cv):
    """Per camera, the RMS distance (px) of each tool's hole centres from the simulator's truth
    (the area centroid of the imaged hole, from `detect_vs_truth --csv`), on the views
    both tools detect and on all views each detects. OpenCV's centres are matched to the nearest
    true hole (its ordering may differ by the board's symmetry)."""
    print("\n| camera | centre error vs truth, RMS px | spectramap | OpenCV |")
    print("|---|---|---|---|")
    out = {}
    for cam in CAMS:
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "c.csv")
            subprocess.run([exe, sim, cam, "--csv", path], check=True, stdout=subprocess.DEVNULL)
            views = {}
            for line in open(path):
                stem, _, *xy = line.strip().split(",")
                views.setdefault(stem, []).append([float(x) for x in xy])
        views = {k: np.array(v) for k, v in views.items()}
        ours = {k: np.linalg.norm(v[:, 2:] - v[:, :2], axis=1) for k, v in views.items() if not np.isnan(v[:, 2:]).any()}
        theirs = {k: np.linalg.norm(c[:, None, :] - views[k][None, :, :2], axis=2).min(axis=1) for k, c in cv[cam]["found"].items()}
        both = sorted(set(ours) & set(theirs))
        rms = lambda e, ks: float(np.sqrt(np.mean(np.square(np.concatenate([e[k] for k in ks]))))) if ks else None
        print(f"| {cam} | views both detect ({len(both)}) | {fmt(rms(ours, both), 4)} | {fmt(rms(theirs, both), 4)} |")
        print(f"| {cam} | all views each detects ({len(ours)} / {len(theirs)}) | {fmt(rms(ours, sorted(ours)), 4)} | {fmt(rms(theirs, sorted(theirs)), 4)} |")
        out[cam] = (rms(ours, sorted(ours)), rms(theirs, sorted(theirs)), rms(ours, both), rms(theirs, both))
        out[cam + "/views"] = views
    return out


def same_solver(sim, board, cv, sizes, views):
    """cv2.calibrateCamera on three sets of centres of the same views (those both tools detect):
    spectramap's (from `detect_vs_truth`), OpenCV's, and the simulator's truth. Tells how much of
    an RMS difference is the solver and how much the centres; with the truth fitting the model to
    ~0 px, a tool's centre error e splits into a part the model absorbs (into wrong parameters),
    sqrt(e^2 - RMS^2), and the RMS it leaves."""
    gt = json.load(open(os.path.join(sim, "gt", "rig.json")))["cameras"]
    obj = object_points(board)
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    print("\n| camera | views | centres | error vs truth px | calibrateCamera RMS px | absorbed px | focal error % | principal point error px |")
    print("|---|---|---|---|---|---|---|---|")
    out = {}
    for cam in CAMS:
        v = views[cam]
        both = sorted(k for k in cv[cam]["found"] if k in v and not np.isnan(v[k][:, 2:]).any())
        if len(both) < 4:
            continue

        def theirs(k):  # OpenCV's centres in the truth's hole order (its ordering may differ by symmetry)
            c = cv[cam]["found"][k]
            return c[np.linalg.norm(v[k][:, None, :2] - c[None], axis=2).argmin(axis=1)].astype(np.float32)

        out[cam] = {}
        for name, pts in (("spectramap", lambda k: v[k][:, 2:4].astype(np.float32)), ("OpenCV", theirs),
                          ("truth", lambda k: v[k][:, :2].astype(np.float32))):
            rms, k_, _, _, _ = cv2.calibrateCamera([obj] * len(both), [pts(k) for k in both], sizes[cam], None, None, criteria=crit)
            g = gt[cam]
            f = 100 * max(abs(k_[0, 0] - g["fx"]) / g["fx"], abs(k_[1, 1] - g["fy"]) / g["fy"])
            pp = float(np.hypot(k_[0, 2] - g["cx"], k_[1, 2] - g["cy"]))
            e = float(np.sqrt(np.mean(np.concatenate([np.sum((pts(k) - v[k][:, :2]) ** 2, axis=1) for k in both]))))
            ab = float(np.sqrt(max(0.0, e * e - rms * rms)))
            out[cam][name] = dict(err=e, rms=rms, absorbed=ab, focal=f, pp=pp)
            print(f"| {cam} | {len(both)} | {name} | {e:.4f} | {rms:.4f} | {ab:.4f} | {f:.3f} | {pp:.2f} |")
    return out


def print_same_solver_spread(outs):
    """Mean (sd) over the sets of the same-solver table."""
    print("\nSame solver (cv2.calibrateCamera) on each tool's centres, views both detect: mean (sd) over the sets")
    print("| camera | centres | error vs truth px | RMS px | absorbed px | focal error % | principal point error px |")
    print("|---|---|---|---|---|---|---|")
    for cam in CAMS:
        for name in ("spectramap", "OpenCV", "truth"):
            rows = [o[cam][name] for o in outs if cam in o]
            if len(rows) < 2:
                continue
            ms = lambda key, p: f"{np.mean([r[key] for r in rows]):.{p}f} ({np.std([r[key] for r in rows], ddof=1):.{p}f})"
            print(f"| {cam} | {name} | {ms('err', 4)} | {ms('rms', 4)} | {ms('absorbed', 4)} | {ms('focal', 3)} | {ms('pp', 2)} |")


def ridges(sim, exe, spec):
    """For views `spec` = "camera:stem,stem,..", how well the image separates neighbouring holes:
    bilinear samples at the true centres of two lattice neighbours (from `detect_vs_truth --csv`)
    and at their midpoint; the ridge is the midpoint minus the two centres' mean, in units
    of the pixel noise (MAD of the pixel minus its 3x3 mean). Asymmetric boards only."""
    cam, stems = spec.split(":")
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "c.csv")
        subprocess.run([exe, sim, cam, "--csv", path], check=True, stdout=subprocess.DEVNULL)
        truth = {}
        for line in open(path):
            stem, _, tx, ty, *_ = line.strip().split(",")
            truth.setdefault(stem, []).append([float(tx), float(ty)])
    per_row = json.load(open(os.path.join(sim, "calib", "board.json")))["pattern_size"][0]

    def bil(img, p):
        x0, y0 = int(np.floor(p[0])), int(np.floor(p[1]))
        fx, fy = p[0] - x0, p[1] - y0
        return (img[y0, x0] * (1 - fx) * (1 - fy) + img[y0, x0 + 1] * fx * (1 - fy) + img[y0 + 1, x0] * (1 - fx) * fy
                + img[y0 + 1, x0 + 1] * fx * fy)

    for stem in stems.split(","):
        img = cv2.imread(os.path.join(sim, "calib", cam, stem + ".png"), cv2.IMREAD_UNCHANGED).astype(np.float64)
        if img.ndim == 3:
            img = img.mean(axis=2)
        noise = np.median(np.abs(img - cv2.blur(img, (3, 3)))[1:-1, 1:-1]) * 1.4826 * np.sqrt(9 / 8)
        t = np.array(truth[stem])
        rows = len(t) // per_row
        print(f"\n{cam} {stem}: pixel noise {noise:.1f}; neighbour pairs (holes a-b): distance px, ridge in noise sigmas")
        out = []
        for i in range(rows - 1):
            for j in range(per_row):
                for jj in (j, j + (1 if i % 2 else -1)):
                    if 0 <= jj < per_row:
                        a, b = i * per_row + j, (i + 1) * per_row + jj
                        m = bil(img, (t[a] + t[b]) / 2) - (bil(img, t[a]) + bil(img, t[b])) / 2
                        out.append((np.linalg.norm(t[a] - t[b]), m / noise, a, b))
        out.sort()
        print("  closest 12: " + ", ".join(f"{a}-{b} {d:.2f} px {r:.1f}" for d, r, a, b in out[:12]))
        print(f"  median ridge {np.median([r for _, r, _, _ in out]):.1f}, of the 10 closest pairs {np.median([r for _, r, _, _ in out[:10]]):.1f}")


ROWS = [("detection rate %", "rate", 1, 100.0), ("views used", "views", 0, 1.0), ("RMS px", "rms", 3, 1.0),
        ("centre error vs truth, RMS px (--centres)", "centres", 4, 1.0),
        ("focal error %", "focal", 3, 1.0), ("principal point error px", "pp", 2, 1.0),
        ("cam_from_rgb translation error mm", "t", 2, 1.0), ("cam_from_rgb rotation error deg", "R", 3, 1.0)]


def table_rows(cam):
    return [r for r in ROWS if cam != "rgb" or r[1] not in ("t", "R")]


def one_set(sim, exe):
    """Both tools on all views and on the views both detect; per camera and metric the four
    errors (spectramap all, OpenCV all, spectramap common, OpenCV common), and timings."""
    board = json.load(open(os.path.join(sim, "calib", "board.json")))
    gt = json.load(open(os.path.join(sim, "gt", "rig.json")))["cameras"]
    t0, c0 = time.time(), time.process_time()
    cv, (found, sizes, rates) = opencv_side(sim, board)
    cv_secs, cv_cpu = time.time() - t0, time.process_time() - c0
    sm, sm_secs, sm_cpu = spectramap_side(sim, exe)
    csim, common = common_sim(sim, sm, found)
    sm_c, _, _ = spectramap_side(csim, exe)
    cv_c = opencv_calibrate(board, {c: {s: found[c][s] for s in common[c]} for c in CAMS}, sizes, rates)
    out = {}
    for cam in CAMS:
        out[cam] = [errors(x.get(cam, {}), gt[cam]) for x in (sm, cv, sm_c, cv_c)]
        for e in out[cam][2:]:
            e["rate"] = None  # the common views are detected by both by construction
    return out, cv, dict(sm_secs=sm_secs, sm_cpu=sm_cpu, cv_secs=cv_secs, cv_cpu=cv_cpu)


def print_set(out):
    print(f"| camera | metric | spectramap, all views | OpenCV {cv2.__version__}, all views | spectramap, views both detect | OpenCV, views both detect |")
    print("|---|---|---|---|---|---|")
    for cam in CAMS:
        for label, key, p, scale in table_rows(cam):
            g = lambda e: None if e.get(key) is None else e[key] * scale
            if all(g(e) is None for e in out[cam]):
                continue
            print(f"| {cam} | {label} | " + " | ".join(fmt(g(e), p) for e in out[cam]) + " |")


def print_spread(sims, outs):
    """Mean and sample standard deviation over the sets, and of the paired difference
    spectramap - OpenCV (same set): 'worse'/'better' only where |mean difference| exceeds the
    difference's set-to-set standard deviation."""
    n = len(outs)
    print(f"\nOver {n} sets ({', '.join(sims)}): mean (sd) per metric; diff = spectramap - OpenCV on the same set")
    print("| camera | metric | views | spectramap | OpenCV | diff | verdict |")
    print("|---|---|---|---|---|---|---|")
    ms = lambda v: f"{np.mean(v):.{p}f} ({np.std(v, ddof=1):.{p}f})" if len(v) > 1 else "-"
    for cam in CAMS:
        for label, key, p, scale in table_rows(cam):
            if key == "views":
                continue
            for which, (a, b) in (("all", (0, 1)), ("both detect", (2, 3))):
                va = [o[cam][a].get(key) for o in outs]
                vb = [o[cam][b].get(key) for o in outs]
                if any(v is None for v in va + vb):
                    continue
                va, vb = np.array(va) * scale, np.array(vb) * scale
                d = va - vb
                if key == "rate":
                    d = -d  # a higher rate is better: report OpenCV - spectramap as the "worse" direction
                sd = np.std(d, ddof=1)
                verdict = "worse" if d.mean() > sd else "better" if d.mean() < -sd else "within spread"
                sign = "" if key != "rate" else " (OpenCV - spectramap)"
                print(f"| {cam} | {label} | {which} | {ms(va)} | {ms(vb)} | {d.mean():+.{p}f} ({sd:.{p}f}){sign} | {verdict} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sim", required=True, nargs="+", help="folder(s) with calib/{rgb,thermal,uv}, calib/board.json, gt/rig.json; "
                    "several: each set's table, then mean and spread over the sets")
    ap.add_argument("--spectramap", required=True, help="path to the spectramap binary")
    ap.add_argument("--discocal", help="folder of the real discocal thermal images (optional)")
    ap.add_argument("--centres", help="path to calib's detect_vs_truth example: also compare hole centres with the truth")
    ap.add_argument("--same-solver", action="store_true", help="also fit cv2.calibrateCamera to spectramap's, OpenCV's and the true "
                    "centres of the views both detect (needs --centres): is an RMS gap the solver or the centres?")
    ap.add_argument("--ridges", help="camera:stem,stem,..: print how well those views separate neighbouring holes (needs --centres)")
    a = ap.parse_args()
    outs, same = [], []
    for i, sim in enumerate(a.sim):
        out, cv, t = one_set(sim, a.spectramap)
        outs.append(out)
        print(f"\n{sim}:")
        print(f"\nwall time: spectramap {t['sm_secs']:.1f} s (whole command incl. PNG decoding and report, all views), OpenCV {t['cv_secs']:.1f} s")
        print(f"CPU time (user + system, all threads): spectramap {t['sm_cpu']:.1f} s, OpenCV {t['cv_cpu']:.1f} s; load average {os.getloadavg()[0]:.1f}")
        if a.centres:
            cvt = centres_vs_truth(sim, a.centres, cv)
            for cam in CAMS:
                for k in range(4):
                    out[cam][k]["centres"] = cvt[cam][k]
            if a.same_solver:
                board = json.load(open(os.path.join(sim, "calib", "board.json")))
                sizes = {cam: tuple(cv2.imread(os.path.join(sim, "calib", cam, sorted(os.listdir(os.path.join(sim, "calib", cam)))[0]),
                                               cv2.IMREAD_UNCHANGED).shape[1::-1]) for cam in CAMS}
                same.append(same_solver(sim, board, cv, sizes, {cam: cvt[cam + "/views"] for cam in CAMS}))
        print()
        print_set(out)
        if i == 0 and a.ridges and a.centres:
            ridges(sim, a.centres, a.ridges)
    if len(outs) > 1:
        print_spread(a.sim, outs)
    if len(same) > 1:
        print_same_solver_spread(same)
    if a.discocal:
        n, cv_ok, sm_ok, rms = discocal(a.discocal, a.spectramap)
        print(f"\nreal thermal (discocal, {n} images, 4x3 symmetric): spectramap detects {sm_ok}/{n} (RMS {rms:.3f} px), OpenCV {cv_ok}/{n}")


if __name__ == "__main__":
    sys.exit(main())
