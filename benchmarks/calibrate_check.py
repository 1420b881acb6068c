"""Calibration of `dtviewer check`'s presets: the data behind the thresholds in dtviewer.core.check.

Prints the figures the README's "Calibration" paragraphs quote:

faces   a population of synthetic faces made by the face demo's generator
        (dtviewer.demos.face): the demo's source and target faces and random
        identities whose proportions (width, depth, eyes, brows, nose, mouth,
        chin...) each lie anywhere from half a step before the source to half a
        step past the target (the demo's two faces differ by one step), with
        random grid sizes and triangulations.  Ordered pairs (source identity,
        target identity), the markers at the demo's landmarks, optionally moved
        to a random vertex within 1 % or 2 % of the source face mask's
        bounding-box diagonal (misplaced markers); the target is the target identity's whole head (as
        in the demo: the mask covers its face) and its mask.  For each pair: the neutral source against the
        neutral target (false alarms), and each of the demo's blendshapes at half
        and full weight as the source reference (detections), without poses and
        with the demo's 32-frame animation of that identity as source poses.
bodies  the paper's horse and camel (107 markers; the ten posed horses), and the
        creature demo's pony and camel with its 27 preset markers and with the
        denser landmarks of tests/bodylike.py, the pony bent at its joints by
        the demo's skinning.
auto    what the automatic choice between the presets sees: the 90th
        percentiles of per-triangle stretch and rotation of several pose
        sequences against their reference, and the boundary length of meshes.
rest    the rest-pose test (face preset, with source poses): each identity's
        neutral face and its expressions (the demo's blendshapes at half and
        full weight) against the rest state of that identity's animation, also
        without the animation's neutral frames and with every other frame; the
        horse and the pony against their body sequences.

    python benchmarks/calibrate_check.py [--section faces|bodies|auto|rest|all] [--pairs 16] [--targets head mask]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from _util import SHARED, machine  # noqa: E402  (also puts tests/ on the path)
from dtviewer.core.check import (EXPRESSION_RATIO, MASK_BOUNDARY, PRESETS, REST_ITERATIONS, REST_SUPPORT,  # noqa: E402
                                 NeutralCheck, boundary_length, check_neutral, pose_spread)
from dtviewer.core.markers import Markers  # noqa: E402
from dtviewer.core.meshio import Mesh, PoseSequence, bbox_diagonal  # noqa: E402
from dtviewer.demos import face as face_demo  # noqa: E402


# ---------------------------------------------------------------------------
# the face population


def random_identity(rng: np.random.Generator) -> face_demo.FaceParams:
    """Face proportions between (and around) the demo's source and target faces."""
    kw = {}
    for f in fields(face_demo.FaceParams):
        if f.name in ("grid", "alternate", "offset"):
            continue
        a, b = getattr(face_demo.SOURCE, f.name), getattr(face_demo.TARGET, f.name)
        kw[f.name] = a + rng.uniform(-0.5, 1.5) * (b - a)
    return replace(face_demo.SOURCE, grid=int(rng.integers(30, 50)), alternate=bool(rng.integers(2)), **kw)


def build_face(p: face_demo.FaceParams, head: bool = False) -> dict:
    """Face ``p`` as a rigged mask (``mesh``, ``landmarks``, ``basis``, ``poses``: the demo's
    animation) and, with ``head``, its whole head (``head``, ``head_landmarks``), as the demo makes them."""
    V, F, u, v = face_demo.face(p)
    landmarks, _ = face_demo.landmark_vertices(p, V)
    basis = np.stack([face_demo.blendshape(p, u, v, name) - V for name in face_demo.SHAPES])
    poses = V[None] + np.einsum("fk,knc->fnc", face_demo.animation(), basis)
    out = {"mesh": Mesh(V, F), "landmarks": landmarks, "basis": basis, "poses": poses}
    if head:
        Vh, Fh = face_demo.head(p)
        out["head"] = Mesh(Vh, Fh)
        out["head_landmarks"] = face_demo.landmark_vertices(p, Vh)[0]
    return out


def jitter(V: np.ndarray, idx: np.ndarray, radius: float, rng: np.random.Generator, diag: float) -> np.ndarray:
    """Each vertex of ``idx`` moved to a random other vertex within ``radius * diag``."""
    if radius <= 0:
        return idx
    out: list[int] = []
    for i in idx:
        near = np.flatnonzero(np.linalg.norm(V - V[i], axis=1) <= radius * diag)
        near = [int(c) for c in near if c not in out and c not in idx[idx != i]]
        out.append(int(rng.choice(near)) if near else int(i))
    return np.asarray(out, np.int64)


def pct(x) -> str:
    x = np.asarray(x, float)
    x = x[~np.isnan(x)]
    return f"{100 * float(np.mean(x)):.0f} %" if x.size else "-"


def faces(args) -> None:
    rng = np.random.default_rng(args.seed)
    ids = [face_demo.SOURCE, face_demo.TARGET] + [random_identity(rng) for _ in range(args.identities)]
    built = [build_face(p, head="head" in args.targets) for p in ids]
    pairs = [(0, 1)] + [tuple(int(x) for x in rng.choice(len(ids), 2, replace=False)) for _ in range(args.pairs - 1)]
    preset = PRESETS["face"]
    neutral_frames = np.flatnonzero(np.abs(face_demo.animation()).max(axis=1) < 0.01)
    from dtviewer.core.check import CheckParams

    preset_ratio, preset_margin = CheckParams().better_ratio, CheckParams().better_margin
    print(f"faces: {len(ids)} identities (the demo's two + {args.identities} random), {len(pairs)} ordered pairs, "
          f"each onto the target identity's {' and '.join(args.targets)}; "
          f"face preset: rotation {preset.threshold_deg:g} deg, stretch {preset.stretch_threshold_pct:g} %, "
          f"{preset.neighbours} neighbours, smoothing {preset.smooth}")
    neutral = {r: [] for r in args.noise}
    chosen = []
    detect = {}
    t0 = time.perf_counter()
    for (i, j), kind in ((pair, kind) for pair in pairs for kind in args.targets):
        S = built[i]
        target = built[j]["head" if kind == "head" else "mesh"]
        target_landmarks = built[j]["head_landmarks" if kind == "head" else "landmarks"]
        seq = PoseSequence(S["poses"], [f"expr-{k:02d}" for k in range(len(S["poses"]))], [None] * len(S["poses"]))
        for radius in args.noise:
            face_size = bbox_diagonal(S["mesh"].vertices)     # misplacement relative to the face, not the head
            m = Markers(np.stack([jitter(S["mesh"].vertices, S["landmarks"], radius, rng, face_size),
                                  jitter(target.vertices, target_landmarks, radius, rng, face_size)], axis=1))
            check = NeutralCheck(S["mesh"], target, m)
            chosen += [check.settings().preset, check.settings(seq.vertices).preset]
            r0 = check.result()
            rp = check.result(seq)
            b = rp.best_source_pose
            neutral[radius].append((r0.score, r0.stretch_score, r0.severity, not r0.comparable, not rp.comparable,
                                    b["improvement_ratio"], b["improvement_margin"],
                                    min(b["improvement_ratio"] / preset_ratio, b["improvement_margin"] / preset_margin)))
            if radius not in (0.0, max(args.noise)):
                continue
            for k, shape in enumerate(face_demo.SHAPES):
                if shape not in args.shapes:
                    continue
                for w in (0.5, 1.0):
                    ref = Mesh(S["mesh"].vertices + w * S["basis"][k], S["mesh"].faces)
                    c = NeutralCheck(ref, target, m, preset="face")   # the automatic choice: above
                    a, b = c.result(), c.result(seq)
                    named = b.best_source_pose["index"] in neutral_frames
                    detect.setdefault((radius, shape, w), []).append(
                        (not a.comparable, not b.comparable, named if not b.comparable else np.nan))
    print(f"  ({time.perf_counter() - t0:.0f} s; automatic preset: {chosen.count('face')} of {len(chosen)} "
          f"choices were 'face')")
    print("  neutral source against neutral target (false alarms):")
    print(f"    marker noise | rotation max / 95th pct | stretch max / 95th pct | severity max | flagged | "
          f"flagged with poses | closest pose improvement: largest ratio (rule {preset_ratio:g}), margin (rule "
          f"{preset_margin:g}), both against the rule")
    for radius, rows in neutral.items():
        R = np.asarray(rows, float)
        print(f"    {100 * radius:4.0f} % diag   | {R[:, 0].max():5.1f} / {np.percentile(R[:, 0], 95):5.1f} deg      "
              f"| {R[:, 1].max():5.1f} / {np.percentile(R[:, 1], 95):5.1f} %        | {R[:, 2].max():.2f}         "
              f"| {pct(R[:, 3]):>7s} | {pct(R[:, 4]):>18s} | {R[:, 5].max():.2f}, {R[:, 6].max():.2f}, "
              f"{R[:, 7].max():.2f}")
    print("  expressive source reference against neutral target: flagged without poses / with poses / "
          "flagged with poses naming a neutral frame (of those flagged with poses)")
    for radius in (0.0, max(args.noise)):
        print(f"    marker noise {100 * radius:.0f} % diag:")
        for shape in args.shapes:
            cells = []
            for w in (0.5, 1.0):
                D = np.asarray(detect[(radius, shape, w)], float)
                cells.append(f"x{w:g}: {pct(D[:, 0]):>5s} / {pct(D[:, 1]):>5s} / {pct(D[:, 2]):>5s}")
            print(f"      {shape:11s} " + "   ".join(cells))


# ---------------------------------------------------------------------------
# the rest-pose test


#: expressions of the rest-pose calibration: name -> the demo's blendshapes at full weight
REST_EXPRESSIONS = {"jaw_open": {"jaw_open": 1.0}, "smile (both)": {"smile_L": 1.0, "smile_R": 1.0},
                    "smile_L": {"smile_L": 1.0}, "brow_up": {"brow_up": 1.0}, "frown": {"frown": 1.0},
                    "pucker": {"pucker": 1.0}, "jaw_left": {"jaw_left": 1.0}, "blink (both)": {"blink_L": 1.0, "blink_R": 1.0},
                    "cheek_puff": {"cheek_puff": 1.0}}


def _time(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def rest(args) -> None:
    """The source reference against the rest state of its own poses (no target): the neutral face
    of each identity against its animation (false alarms), each expression at half and full weight
    (detections); the same with the animation's neutral frames left out, and with every other frame
    only; body sequences against their rest pose (why the body preset does not judge it)."""
    from dtviewer.core.check import RestPose, stretch_pct

    preset = PRESETS["face"]
    thr = (preset.rest_threshold_deg, preset.rest_stretch_threshold_pct)
    rng = np.random.default_rng(args.seed)
    ids = [face_demo.SOURCE, face_demo.TARGET] + [random_identity(rng) for _ in range(args.identities)]
    W = face_demo.animation()
    neutral_frames = np.flatnonzero(np.abs(W).max(axis=1) < 0.01)
    frames = {"all 32 frames": np.arange(len(W)),
              f"without the {len(neutral_frames)} neutral frames": np.setdiff1d(np.arange(len(W)), neutral_frames),
              "every other frame (16)": np.arange(0, len(W), 2)}
    print(f"rest pose: face preset thresholds {thr[0]:g} deg, {thr[1]:g} %, {args.rest_iterations} refinement(s) of "
          f"the rest state; {len(ids)} identities (the demo's two + {args.identities} random), each with the demo's "
          "animation made on it")
    t0 = time.perf_counter()
    rows: dict = {}
    for p in ids:
        S = build_face(p)
        V0 = S["mesh"].vertices
        refs = [("neutral", 0.0, V0)]
        for name, shapes in REST_EXPRESSIONS.items():
            delta = sum(w * S["basis"][face_demo.SHAPES.index(k)] for k, w in shapes.items())
            refs += [(name, w, V0 + w * delta) for w in (0.5, 1.0)]
        for label, sel in frames.items():
            poses = S["poses"][sel]
            for name, w, V in refs:
                rp = RestPose(Mesh(V, S["mesh"].faces), poses)
                j = rp.judge(poses, *thr, iterations=args.rest_iterations)
                i = int(j["closest"])
                judged = np.where(j["supported"], j["severity"], 0.0)      # what the check judges
                rows.setdefault((label, name, w), []).append(
                    (judged.max(), j["angles"].max(), float(stretch_pct(j["stretch"].max())),
                     judged.max() > 1.0, j["pose_severity"][i] <= 1.0, sel[i] in neutral_frames,
                     j["severity"].max(), bool(((j["severity"] > 1.0) & ~j["supported"]).any())))
    print(f"  ({time.perf_counter() - t0:.0f} s)")
    for label in frames:
        print(f"  poses: {label}")
        print("    reference          | weight | rest severity min / median / max | rotation max | stretch max "
              "| flagged | offered pose at rest / a neutral frame | without the support rule: largest severity, "
              "flagged | some place not judged")
        for name in ["neutral", *REST_EXPRESSIONS]:
            for w in ((0.0,) if name == "neutral" else (0.5, 1.0)):
                R = np.asarray(rows[(label, name, w)], float)
                print(f"    {name:18s} | {'-' if name == 'neutral' else f'x{w:g}':>6s} | {R[:, 0].min():5.2f} / "
                      f"{np.median(R[:, 0]):5.2f} / {R[:, 0].max():5.2f}        | {R[:, 1].max():5.1f} deg   | "
                      f"{R[:, 2].max():6.1f} %  | {pct(R[:, 3]):>7s} | {pct(R[:, 4]):>5s} / {pct(R[:, 5]):>5s}"
                      f"         | {R[:, 6].max():5.2f}, {pct(R[:, 6] > 1.0):>5s}                  | {pct(R[:, 7]):>5s}")
    # body sequences: the rest pose of a gallop or a walk is no pose of the sequence
    from dtviewer.core.meshio import load_mesh, load_poses
    from dtviewer.demos import load_demo

    seqs = []
    if (SHARED / "horse-reference.obj").exists():
        horse = load_mesh(SHARED / "horse-reference.obj")
        seqs.append(("horse reference, the ten horse poses", horse,
                     load_poses(sorted(SHARED.glob("horse-[0-9]*.obj")), horse).vertices))
    cr = load_demo("creature")
    seqs.append(("pony reference, the pony's walk", cr.source, cr.poses.vertices))
    # what the test costs: the face demo's check with its animation, with and without the rest-pose
    # test (medians of 5 runs, the same run), and the test alone on finer grids of the demo's face
    from dtviewer.demos import load_demo as _load

    fd = _load("face")
    off = dict(rest_threshold_deg=np.inf, rest_stretch_threshold_pct=np.inf)
    t_off = np.median([_time(lambda: check_neutral(fd.source, fd.target, fd.markers, poses=fd.poses, **off))
                       for _ in range(5)])
    t_on = np.median([_time(lambda: check_neutral(fd.source, fd.target, fd.markers, poses=fd.poses))
                      for _ in range(5)])
    print(f"  time: the face demo's check with its {len(fd.poses)} poses {t_on:.2f} s with the rest-pose test, "
          f"{t_off:.2f} s without (ratio {t_on / t_off:.2f}; medians of 5 runs)")
    for cells in (200, 400):
        p, _ = face_demo.high_resolution(cells)
        S = build_face(p)
        t = _time(lambda: RestPose(S["mesh"], S["poses"]).judge(S["poses"], *thr))
        print(f"  time: the rest-pose test alone on the face at {S['mesh'].n_vertices} vertices, "
              f"{len(S['poses'])} poses: {t:.2f} s (one run)")
    for label, mesh, poses in seqs:
        j = RestPose(mesh, poses).judge(poses, *thr, iterations=args.rest_iterations)
        bad = j["severity"] > 1.0
        print(f"  body: {label}: rest severity {j['severity'].max():.2f} (rotation {j['angles'].max():.1f} deg, "
              f"stretch {float(stretch_pct(j['stretch'].max())):.1f} %), the closest pose "
              f"{j['pose_severity'][int(j['closest'])]:.2f}; of the {int(bad.sum())} sample points above 1, "
              f"{int((bad & j['supported']).sum())} have a rest state in the frames (at least "
              f"{max(3, int(np.ceil(REST_SUPPORT * len(poses))))} frames at rest there)")


# ---------------------------------------------------------------------------
# bodies


def bodies(args) -> None:
    from dtviewer.core.markers import load_markers
    from dtviewer.core.meshio import load_mesh, load_poses

    import bodylike

    if (SHARED / "horse-reference.obj").exists():
        horse = load_mesh(SHARED / "horse-reference.obj")
        camel = load_mesh(SHARED / "camel-reference.obj")
        markers = load_markers(SHARED / "horse-camel.cons", horse.n_vertices, camel.n_vertices)
        poses = load_poses(sorted(SHARED.glob("horse-[0-9]*.obj")), horse)
        check = NeutralCheck(horse, camel, markers)
        r = check.result(poses)
        print(f"horse vs camel, 107 markers: {r.preset} preset ({r.preset_reason}); rotation {r.score:.1f} deg, "
              f"stretch {r.stretch_score:.0f} %; with the ten poses: {'comparable' if r.comparable else 'NOT comparable'}, "
              f"closest pose {r.best_source_pose['name']} (severity {r.best_source_pose['severity']:.2f} against "
              f"{r.severity:.2f}, improvement ratio {r.best_source_pose['improvement_ratio']:.2f})")
        scores = [check.score(v, check.settings(poses)) for v in poses.vertices]
        print(f"  posed horses as source reference against the camel: rotation {min(scores):.1f}-{max(scores):.1f} deg")
        idx = markers.source
        own = Markers(np.stack([idx, idx], axis=1))
        flags, best = [], []
        for k in range(len(poses)):
            rr = check_neutral(horse, Mesh(poses.vertices[k], horse.faces), own, poses=poses)
            flags.append((rr.score, not rr.comparable))
            best.append(rr.best_source_pose["index"] == k)
        s = np.asarray(flags)
        print(f"  posed horse as target, horse reference (the paper's 107 horse vertices as markers): rotation "
              f"{s[:, 0].min():.1f}-{s[:, 0].max():.1f} deg, flagged {pct(s[:, 1])}, own pose named {pct(best)}")
    else:
        print(f"horse vs camel: {SHARED} not found, skipped")
    sc = bodylike.scene()
    dense = bodylike.markers()
    with_rest = PoseSequence(np.concatenate([sc.poses.vertices, sc.source.vertices[None]]),
                             sc.poses.names + ["neutral"], [None] * (len(sc.poses) + 1))
    for label, m in (("27 preset markers", sc.markers), (f"{len(dense)} landmarks", dense)):
        c = NeutralCheck(sc.source, sc.target, m)
        r, rp = c.result(), c.result(sc.poses)
        print(f"pony vs camel, {label}: rotation {r.score:.1f} deg ({r.preset}); with the walk: "
              f"{'comparable' if rp.comparable else 'NOT comparable'} ({rp.preset}, improvement ratio "
              f"{rp.best_source_pose['improvement_ratio']:.2f})")
        for name in bodylike.BENDS:
            cells = []
            for w in (0.5, 1.0):
                cb = NeutralCheck(bodylike.bent_pony(name, w), sc.target, m)
                a, b = cb.result(), cb.result(with_rest)
                cells.append(f"x{w:g}: {a.score:5.1f} deg {'flagged' if not a.comparable else 'passes '}, with poses "
                             f"{'flagged' if not b.comparable else 'passes '} ({b.best_source_pose['name']})")
            print(f"  {name:17s} " + " | ".join(cells))


# ---------------------------------------------------------------------------
# the automatic choice


def auto(args) -> None:
    from dtviewer.core.meshio import load_mesh, load_poses
    from dtviewer.demos import load_demo

    import bodylike

    print(f"automatic preset: face when the poses' stretch (%) is at least {EXPRESSION_RATIO:g} x their rotation "
          f"(deg); without poses, face when a mesh's boundary is at least {MASK_BOUNDARY:g} x its bounding-box "
          "diagonal")
    rows = []
    fc = load_demo("face")
    rows.append(("face demo animation", fc.source, fc.poses.vertices))
    rng = np.random.default_rng(args.seed)
    for k in range(3):
        f = build_face(random_identity(rng))
        rows.append((f"face identity {k + 1} animation", f["mesh"], f["poses"]))
    cr = load_demo("creature")
    rows.append(("pony walk", cr.source, cr.poses.vertices))
    rows.append(("pony walk at 25 % amplitude", cr.source,
                 cr.source.vertices[None] + 0.25 * (cr.poses.vertices - cr.source.vertices[None])))
    rows.append(("pony bends (tests/bodylike.py)", cr.source,
                 np.stack([bodylike.bent_pony(n, w).vertices for n in bodylike.BENDS for w in (0.5, 1.0)])))
    if (SHARED / "horse-reference.obj").exists():
        horse = load_mesh(SHARED / "horse-reference.obj")
        rows.append(("the ten horse poses", horse, load_poses(sorted(SHARED.glob("horse-[0-9]*.obj")), horse).vertices))
    for label, mesh, poses in rows:
        rot, stretch = pose_spread(mesh, poses)
        print(f"  {label:32s} rotation {rot:5.1f} deg, stretch {stretch:5.1f} %: ratio {stretch / max(rot, 1e-9):.2f}")
    meshes = [("face demo source", fc.source), ("face demo target", fc.target), ("pony", cr.source),
              ("creature camel", cr.target)]
    if (SHARED / "horse-reference.obj").exists():
        meshes += [("horse", load_mesh(SHARED / "horse-reference.obj")),
                   ("camel", load_mesh(SHARED / "camel-reference.obj"))]
    import facelike

    V, F = facelike.head()
    meshes.append(("closed head with a mouth slit (tests/facelike.py)", Mesh(V, F)))
    for label, mesh in meshes:
        print(f"  {label:50s} boundary {boundary_length(mesh.vertices, mesh.faces) / bbox_diagonal(mesh.vertices):.2f} "
              "diagonals")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--section", choices=("faces", "bodies", "auto", "rest", "all"), default="all")
    ap.add_argument("--identities", type=int, default=8, help="random face identities besides the demo's two")
    ap.add_argument("--pairs", type=int, default=16, help="ordered face pairs (the demo's pair first)")
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 0.01, 0.02],
                    help="marker displacement radii (bounding-box diagonals)")
    ap.add_argument("--targets", nargs="+", choices=("head", "mask"), default=["head", "mask"],
                    help="target of each face pair: the target identity's whole head (as in the demo) and/or "
                         "its mask")
    ap.add_argument("--shapes", nargs="+", choices=face_demo.SHAPES,
                    default=["jaw_open", "jaw_left", "pucker", "smile_L", "brow_up", "frown"],
                    help="the demo's blendshapes tried as the expression of the source reference")
    ap.add_argument("--rest-iterations", type=int, default=REST_ITERATIONS,
                    help="refinements of the rest state in the rest-pose section (the check uses the default)")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    if args.section in ("auto", "all"):
        auto(args)
    if args.section in ("bodies", "all"):
        bodies(args)
    if args.section in ("rest", "all"):
        rest(args)
    if args.section in ("faces", "all"):
        faces(args)


if __name__ == "__main__":
    main()
