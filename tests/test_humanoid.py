"""Humanoid mapping by meaning (hierarchy and geometry, names only as a check) on every
skeleton in ../shared/data, renamed into other conventions and with no names at all;
retargeting any BVH clip onto the demo model and the MakeHuman body; refusals; BVH and
JSON reading back the same animation; a bundle built from a glTF skeleton animating."""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import layeranim_rs as la
from conftest import need
from layeranim_rs import humanoid
from layeranim_rs.cli import main
from layeranim_rs.motion import load_motion, save_motion

rt = importlib.import_module("layeranim_rs.retarget")

SIDES = ("left", "right")
LIMB = ("UpperLeg", "LowerLeg", "Foot", "UpperArm", "LowerArm", "Hand")


def _truth(centre: tuple[str, str, str], left: list[str], right: list[str]) -> dict[str, str]:
    t = dict(zip(("hips", "spine", "head"), centre, strict=True))
    for side, names in (("left", left), ("right", right)):
        t.update({f"{side}{p}": n for p, n in zip(LIMB, names, strict=True)})
    return t


CMU = _truth(
    ("Hips", "LowerBack", "Head"),
    ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftArm", "LeftForeArm", "LeftHand"],
    ["RightUpLeg", "RightLeg", "RightFoot", "RightArm", "RightForeArm", "RightHand"],
)
BIPED = {**CMU, "spine": "Spine"}  # the library biped (the demo model's skeleton)
BANDAI = _truth(
    ("Hips", "Spine", "Head"),
    ["UpperLeg_L", "LowerLeg_L", "Foot_L", "UpperArm_L", "LowerArm_L", "Hand_L"],
    ["UpperLeg_R", "LowerLeg_R", "Foot_R", "UpperArm_R", "LowerArm_R", "Hand_R"],
)
MAKEHUMAN = _truth(
    ("root", "spine05", "head"),
    [f"{b}.L" for b in ("upperleg01", "lowerleg01", "foot", "upperarm01", "lowerarm01", "wrist")],
    [f"{b}.R" for b in ("upperleg01", "lowerleg01", "foot", "upperarm01", "lowerarm01", "wrist")],
)
# CesiumMan's joints are unnamed (node2…); it faces +X (toes and knees), so its left is -Z
CESIUM = _truth(
    ("node2", "node11", "node19"),
    ["node7", "node8", "node9", "node16", "node17", "node18"],
    ["node3", "node4", "node5", "node13", "node14", "node15"],
)

# other conventions: canonical bone → name (side filled in)
CONVENTIONS: dict[str, dict[str, str]] = {
    "mixamo": {
        "hips": "mixamorig:Hips",
        "spine": "mixamorig:Spine",
        "chest": "mixamorig:Spine1",
        "upperChest": "mixamorig:Spine2",
        "neck": "mixamorig:Neck",
        "head": "mixamorig:Head",
        "UpperLeg": "mixamorig:{S}UpLeg",
        "LowerLeg": "mixamorig:{S}Leg",
        "Foot": "mixamorig:{S}Foot",
        "Toes": "mixamorig:{S}ToeBase",
        "Shoulder": "mixamorig:{S}Shoulder",
        "UpperArm": "mixamorig:{S}Arm",
        "LowerArm": "mixamorig:{S}ForeArm",
        "Hand": "mixamorig:{S}Hand",
    },
    "blender": {
        "hips": "pelvis",
        "spine": "spine",
        "chest": "spine.001",
        "upperChest": "spine.002",
        "neck": "neck",
        "head": "head",
        "UpperLeg": "thigh.{s}",
        "LowerLeg": "shin.{s}",
        "Foot": "foot.{s}",
        "Toes": "toe.{s}",
        "Shoulder": "shoulder.{s}",
        "UpperArm": "upper_arm.{s}",
        "LowerArm": "forearm.{s}",
        "Hand": "hand.{s}",
    },
    "prefix": {
        "hips": "Pelvis",
        "spine": "Spine1",
        "chest": "Spine2",
        "upperChest": "Spine3",
        "neck": "Neck",
        "head": "Head",
        "UpperLeg": "{s}_Thigh",
        "LowerLeg": "{s}_Calf",
        "Foot": "{s}_Foot",
        "Toes": "{s}_Toe0",
        "Shoulder": "{s}_Clavicle",
        "UpperArm": "{s}_UpperArm",
        "LowerArm": "{s}_Forearm",
        "Hand": "{s}_Hand",
    },
    "smpl": {  # SMPL: the upper arm is called shoulder, the thigh hip
        "hips": "Pelvis",
        "spine": "Spine1",
        "chest": "Spine2",
        "upperChest": "Spine3",
        "neck": "Neck",
        "head": "Head",
        "UpperLeg": "{s}_Hip",
        "LowerLeg": "{s}_Knee",
        "Foot": "{s}_Ankle",
        "Toes": "{s}_Foot",
        "Shoulder": "{s}_Collar",
        "UpperArm": "{s}_Shoulder",
        "LowerArm": "{s}_Elbow",
        "Hand": "{s}_Wrist",
    },
    "unreal": {
        "hips": "pelvis",
        "spine": "spine_01",
        "chest": "spine_02",
        "upperChest": "spine_03",
        "neck": "neck_01",
        "head": "head",
        "UpperLeg": "thigh_{l}",
        "LowerLeg": "calf_{l}",
        "Foot": "foot_{l}",
        "Toes": "ball_{l}",
        "Shoulder": "clavicle_{l}",
        "UpperArm": "upperarm_{l}",
        "LowerArm": "lowerarm_{l}",
        "Hand": "hand_{l}",
    },
}

# CMU's other common naming (e.g. the converted asf/amc sets): LeftShoulder is the upper arm
CMU_OTHER = {
    "LHipJoint": "LHipJoint",
    "LeftUpLeg": "LeftHip",
    "LeftLeg": "LeftKnee",
    "LeftFoot": "LeftAnkle",
    "LeftToeBase": "LeftToe",
    "LowerBack": "lowerback",
    "Spine": "Chest",
    "Spine1": "Chest2",
    "Neck": "lowerneck",
    "Neck1": "upperneck",
    "LeftShoulder": "LeftCollar",
    "LeftArm": "LeftShoulder",
    "LeftForeArm": "LeftElbow",
    "LeftHand": "LeftWrist",
    "LeftFingerBase": "LeftFingers",
    "LeftHandIndex1": "LeftIndex",
    "LThumb": "LeftThumb",
}
CMU_OTHER.update(
    {
        k.replace("Left", "Right").replace("LH", "RH").replace("LT", "RT"): v.replace(
            "Left", "Right"
        ).replace("LH", "RH")
        for k, v in list(CMU_OTHER.items())
        if "Left" in k or k[0] == "L"
    }
)


def _skeleton_with(sk: la.Skeleton, names: list[str]) -> la.Skeleton:
    return la.Skeleton(names, sk.parents, sk.rest_offsets, sk.rest_rotations)


def _figure_with(fig: Any, names: list[str]) -> Any:
    if isinstance(fig, la.Motion):
        return la.Motion(
            _skeleton_with(fig.skeleton, names),
            fig.local_rotations,
            fig.root_translations,
            fig.frame_time,
            fig.local_translations,
        )
    return _skeleton_with(fig, names)


def _names(fig: Any) -> list[str]:
    return list((fig.skeleton if isinstance(fig, la.Motion) else fig).names)


def rename(fig: Any, convention: str) -> tuple[Any, Callable[[str], str]]:
    """The figure with its joints renamed; returns it and old name → new name."""
    names = _names(fig)
    if convention == "unnamed":
        new = [f"j{i}" for i in range(len(names))]
    elif convention == "cmu_other":
        new = [CMU_OTHER.get(n, n) for n in names]
    elif convention == "mirrored":  # names contradict the geometry: sides swapped
        swap = {"Left": "Right", "Right": "Left", "_L": "_R", "_R": "_L", ".L": ".R", ".R": ".L"}
        new = []
        for n in names:
            for a, b in swap.items():
                if a in n:
                    n = n.replace(a, b)
                    break
            new.append(n)
    else:
        found = humanoid.humanoid_map(fig)
        conv = CONVENTIONS[convention]
        by_joint = {}
        for bone, joint in found.items():
            side = next((s for s in SIDES if bone.startswith(s)), None)
            part = bone[len(side) :] if side else bone
            pattern = conv[part]
            by_joint[joint] = pattern.format(
                S=(side or "").capitalize(), s=(side or "x")[0].upper(), l=(side or "x")[0]
            )
        new = [by_joint.get(n, f"bone{i:03d}") for i, n in enumerate(names)]
    table = dict(zip(names, new, strict=True))
    return _figure_with(fig, new), table.__getitem__


def _sources(shared: Path) -> list[tuple[str, Callable[[], Any], dict[str, str]]]:
    from layeranim_rs.io import load_skeleton

    out: list[tuple[str, Callable[[], Any], dict[str, str]]] = []
    for f in sorted((shared / "mocap_bvh").glob("*/*.bvh")):
        truth = BANDAI if "bandai" in str(f) else CMU
        out.append((f.name, lambda f=f: load_motion(f), truth))
    mh = shared / "makehuman"
    if (mh / "default.mhskel").exists():
        out.append(("default.mhskel", lambda: load_skeleton(mh / "default.mhskel"), MAKEHUMAN))
        # a Z-up rest pose (MakeHuman's exported T-pose file)
        out.append(("tpose.bvh", lambda: load_motion(mh / "tpose.bvh").skeleton, MAKEHUMAN))
    cm = shared / "rigged_gltf/CesiumMan/CesiumMan.glb"
    if cm.exists():
        out.append(("CesiumMan.glb", lambda: load_skeleton(cm), CESIUM))
    return out


def _demo_skeleton() -> la.Skeleton:
    from layeranim_rs.pipeline.layered import template_skeleton
    from layeranim_rs.pipeline.library import template

    return template_skeleton(template("biped"))


CASES = ["original", "unnamed", "mirrored", *CONVENTIONS, "cmu_other"]


@pytest.mark.parametrize("convention", CASES)
def test_the_required_bones_are_found_in_every_convention(
    shared_data: Path, convention: str
) -> None:
    checked = 0
    sources = [*_sources(shared_data), ("biped", _demo_skeleton, BIPED)]
    for label, load, truth in sources:
        if convention == "cmu_other" and truth not in (CMU, BIPED):
            continue
        fig = load()
        renamed, new = (fig, str) if convention == "original" else rename(fig, convention)
        got = humanoid.humanoid_map(renamed)
        want = {b: new(j) for b, j in truth.items()}
        wrong = {b: (got.get(b), want[b]) for b in humanoid.REQUIRED if got.get(b) != want[b]}
        assert not wrong, f"{label} in {convention} naming: {wrong}"
        checked += 1
    assert checked >= 2


def test_humanoid_map_api_and_name_hints() -> None:
    assert la.humanoid_map is humanoid.humanoid_map
    assert humanoid.name_bone("mixamorig:LeftUpLeg") == "leftUpperLeg"
    assert humanoid.name_bone("thigh.L") == "leftUpperLeg"
    assert humanoid.name_bone("L_Thigh") == "leftUpperLeg"
    assert humanoid.name_bone("thigh_r") == "rightUpperLeg"
    assert humanoid.name_bone("LeftForeArm") == "leftLowerArm"
    assert humanoid.name_bone("Hand_R") == "rightHand"
    assert humanoid._side("左足首") == "left" and humanoid._side("右手") == "right"
    assert humanoid._side("Lf_foot") == "left" and humanoid._side("Spine") is None
    assert humanoid.name_bone("Head_end") is None and humanoid.name_bone("LeftHandIndex1") is None
    assert len(humanoid.REQUIRED) == 15
    # a chain is no humanoid: nothing required is found, and nothing is made up
    sk = la.Skeleton([f"j{i}" for i in range(4)], [-1, 0, 1, 2], np.eye(4, 3))
    assert humanoid.missing(humanoid.resolve(sk)[1]) == humanoid.REQUIRED


def _prune(m: la.Motion, joint: str) -> la.Motion:
    """The clip without ``joint`` and its descendants."""
    sk = m.skeleton
    drop = {sk.index(joint)}
    for j in sk.order():
        if sk.parents[j] in drop:
            drop.add(j)
    keep = [j for j in range(len(sk)) if j not in drop]
    remap = {j: i for i, j in enumerate(keep)}
    parents = [remap[sk.parents[j]] if sk.parents[j] >= 0 else -1 for j in keep]
    s2 = la.Skeleton([sk.names[j] for j in keep], parents, sk.rest_offsets[keep])
    lt = None if m.local_translations is None else m.local_translations[:, keep]
    return la.Motion(s2, m.local_rotations[:, keep], m.root_translations, m.frame_time, lt)


def test_a_clip_missing_a_required_bone_is_refused_with_the_names(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    walk = load_motion(need(shared_data / "mocap_bvh/cmu/02_01.bvh"))
    no_arm = _prune(walk, "LeftForeArm")
    target = _demo_skeleton()
    with pytest.raises(la.MappingError, match=r"leftLowerArm.*leftHand.*--map") as e:
        rt.retarget(no_arm, target)
    assert "rightHand" not in str(e.value)
    # the CLI says it in one line
    clip = tmp_path / "no_arm.bvh"
    save_motion(no_arm, clip)
    assert (
        main(
            [
                "motion",
                "retarget",
                str(clip),
                "--to",
                str(_save_demo(tmp_path)),
                "-o",
                str(tmp_path / "o.bvh"),
            ]
        )
        == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "leftHand" in err[0]
    assert not (tmp_path / "o.bvh").exists()


def _save_demo(tmp_path: Path) -> Path:
    from layeranim_rs.io import save_skeleton

    p = tmp_path / "biped.json"
    save_skeleton(_demo_skeleton(), p)
    return p


def test_maps_in_every_form_give_the_same_clip(shared_data: Path, tmp_path: Path) -> None:
    walk = load_motion(need(shared_data / "mocap_bvh/cmu/02_01.bvh"))
    target = _demo_skeleton()
    auto = rt.retarget(walk, target)
    pairs = rt.auto_map(walk, target)  # {target: source}
    canonical = humanoid.humanoid_map(walk)
    for form in (pairs, {s: t for t, s in pairs.items()}, canonical):
        p = tmp_path / "map.json"
        p.write_text(json.dumps(form, indent=1))
        got = rt.retarget(walk, target, p)
        assert np.abs(got.joint_positions() - auto.joint_positions()).max() < 1e-9
    # an unknown joint is named with its line
    p.write_text('{\n  "leftHand": "NoSuchJoint"\n}\n')
    with pytest.raises(la.FormatError, match=r"map.json:2: .*NoSuchJoint"):
        rt.retarget(walk, target, p)


def test_cmu_other_naming_drives_the_legs_like_the_usual_naming(shared_data: Path) -> None:
    """The reported failure: a CMU clip in CMU's other naming glided with straight
    legs. Renamed, it must give the same animation on the demo skeleton."""
    target = _demo_skeleton()
    for f in sorted((shared_data / "mocap_bvh/cmu").glob("*.bvh")):
        m = load_motion(f)
        other, _ = rename(m, "cmu_other")
        a = rt.retarget(m, target).joint_positions()
        b = rt.retarget(other, target).joint_positions()
        assert np.abs(a - b).max() < 1e-9 * target.size(), f.name
        unnamed, _ = rename(m, "unnamed")
        c = rt.retarget(unnamed, target).joint_positions()
        assert np.abs(a - c).max() < 1e-9 * target.size(), f.name


def _every_clip(shared: Path, max_frames: int = 120) -> list[tuple[str, la.Motion]]:
    out = []
    for f in sorted((shared / "mocap_bvh").glob("*/*.bvh")):
        m = load_motion(f)
        step = max(1, m.frames // max_frames)
        if step > 1:  # keep runtime modest: every step-th frame
            lt = None if m.local_translations is None else m.local_translations[::step]
            m = la.Motion(
                m.skeleton,
                m.local_rotations[::step],
                m.root_translations[::step],
                m.frame_time * step,
                lt,
            )
        out.append((f.name, m))
    if not out:
        pytest.skip("no BVH clips in the shared data")
    return out


def _check_on_figure(
    label: str,
    clip: la.Motion,
    out: la.Motion,
    target: la.Skeleton,
    low: np.ndarray,
    floor: float,
    cm: float,
) -> None:
    tidx = humanoid.resolve(target)[1]
    # every required bone of the figure is driven: its world rotation changes
    _, wr = out.fk()
    for b in humanoid.REQUIRED:
        q = wr[:, tidx[b]]
        turn = 1 - np.abs(np.einsum("fk,k->f", q, q[0]))
        assert turn.max() > 1e-6, f"{label}: {b} does not move"
    planted = rt.contacts(clip).any(axis=1)
    h = (low - floor) / cm  # centimetres above the floor
    if planted.any():
        assert np.abs(h[planted]).max() <= 2.0, f"{label}: {h[planted].min()}…{h[planted].max()}"
    assert h.min() >= -3.0, f"{label}: sinks {h.min():.2f} cm"


def test_every_clip_on_the_demo_model_stays_on_the_floor(shared_data: Path) -> None:
    from layeranim_rs.pipeline.layered import build
    from layeranim_rs.pipeline.library import demo_subject

    subject, _ = demo_subject()
    model, _ = build(subject, library="biped")
    for name, clip in _every_clip(shared_data):
        out = model.prepare_motion(clip)
        low = model.lowest_heights(out)
        _check_on_figure(name, clip, out, model.skeleton, low, model.floor(), 0.01)
        rep = model.ground_report
        assert abs(rep["lowest_planted_median"]) < 0.02 and rep["lowest_min"] > -0.03


def test_every_clip_on_the_makehuman_body_stays_on_the_floor(shared_data: Path) -> None:
    from layeranim_rs.benchmarks.deform_quality import makehuman

    need(shared_data / "makehuman/default_weights.mhw")
    body, skel, joints, weights = makehuman(shared_data)
    lbs = la.LinearBlendSkinning(body, skel, joints, weights)
    buf = np.empty((body.n_vertices, 3), np.float32)
    floor = float(body.vertices[:, 1].min())

    def lowest(m: la.Motion) -> np.ndarray:
        out = np.empty(m.frames)
        for f in range(m.frames):
            lbs.deform_into(m.pose(f), buf)
            out[f] = buf[:, 1].min()
        return out

    for name, clip in _every_clip(shared_data, 60):
        out = rt.retarget(clip, skel)
        out, _ = rt.settle_on_floor(out, rt.contacts(clip).any(axis=1), lowest, floor)
        # MakeHuman lengths are decimetres: 1 cm = 0.1
        _check_on_figure(name, clip, out, skel, lowest(out), floor, 0.1)
        # --lock-feet pins the ankles (MakeHuman legs have twist joints in between)
        ankles = rt.contacts(clip, toes=False)
        locked, skipped = rt.lock_feet(out, ankles)
        assert not skipped
        free, pinned = rt.ankle_slide(out, ankles), rt.ankle_slide(locked, ankles)
        assert pinned <= 0.5 * free + 1e-9, f"{name}: slide {free:.3g} -> {pinned:.3g}"
        # the arms stay out of the chest: the body keeps its volume (Bandai clips lost
        # 22-27% when their zero pose was taken as the rest pose)
        vols = []
        for f in range(0, out.frames, max(1, out.frames // 8)):
            lbs.deform_into(out.pose(f), buf)
            vols.append(body.with_vertices(buf).signed_volume() / body.signed_volume())
        assert min(vols) > 0.85, f"{name}: volume {min(vols):.3f}"


def test_retargeted_clips_read_back_the_same_from_bvh_and_json(
    shared_data: Path, tmp_path: Path
) -> None:
    from layeranim_rs.benchmarks.deform_quality import makehuman

    targets = [_demo_skeleton()]
    if (shared_data / "makehuman/default.mhskel").exists():
        targets.append(makehuman(shared_data)[1])
    for name, clip in _every_clip(shared_data, 40):
        for target in targets:
            out = rt.retarget(clip, target)
            want = out.joint_positions()
            for suffix in (".bvh", ".json"):
                p = tmp_path / f"o{suffix}"
                save_motion(out, p)
                back = load_motion(p)
                ix = [back.skeleton.names.index(n) for n in target.names]
                err = np.abs(back.joint_positions()[:, ix] - want).max()
                assert err <= 1e-6 * target.size(), f"{name} {suffix}: {err}"
            text = (tmp_path / "o.bvh").read_text()
            assert text.split("OFFSET", 2)[1].split()[:3] == ["0", "0", "0"]


def test_motion_map_prints_the_table(shared_data: Path, capsys: pytest.CaptureFixture[str]) -> None:
    clip = need(shared_data / "mocap_bvh/cmu/02_01.bvh")
    bandai = need(shared_data / "mocap_bvh/bandai_namco/dataset-1_walk_normal_002.bvh")
    assert main(["motion", "map", str(clip), str(bandai)]) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if line.startswith("*leftUpperArm"))
    assert row.split()[1:] == ["LeftArm", "UpperArm_L"]
    assert main(["motion", "map", str(clip), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)[str(clip)]
    assert d["missing"] == [] and d["bones"]["leftHand"] == "LeftHand"


def test_a_bundle_built_from_a_gltf_skeleton_animates(shared_data: Path, tmp_path: Path) -> None:
    """The bundle's own round trip (skeleton stored as offsets and rotations, re-bound on
    loading) must never refuse it."""
    from layeranim_rs.io.gltf import load_skinned_mesh
    from layeranim_rs.pipeline.bundle import load_bundle, save_bundle
    from layeranim_rs.pipeline.layered import build, from_bundle, to_bundle

    glb = need(shared_data / "rigged_gltf/CesiumMan/CesiumMan.glb")
    mesh, sk, _joints, _weights = load_skinned_mesh(glb)
    model, _ = build(mesh, control=mesh, skeleton=sk)
    save_bundle(to_bundle(model), tmp_path / "c.lam")
    again = from_bundle(load_bundle(tmp_path / "c.lam"), "c.lam")
    walk = load_motion(need(shared_data / "mocap_bvh/cmu/02_01.bvh"), scale="cmu")
    clip = again.prepare_motion(walk)
    assert clip.frames == walk.frames
    # a bundle whose parts disagree is still refused
    from layeranim_rs.pipeline.layered import _same_binding as binding_agrees

    a = np.linspace(0, 1, 10)
    assert binding_agrees(a, a + 1e-12) and not binding_agrees(a, a + 1e-6)


def test_animate_cli_maps_refuses_and_locks_feet(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from layeranim_rs.pipeline.bundle import save_bundle
    from layeranim_rs.pipeline.layered import build, to_bundle
    from layeranim_rs.pipeline.library import demo_subject

    walk = load_motion(need(shared_data / "mocap_bvh/cmu/02_01.bvh"))
    short = la.Motion(
        walk.skeleton, walk.local_rotations[:60], walk.root_translations[:60], walk.frame_time
    )
    other, _ = rename(short, "cmu_other")
    clip = tmp_path / "other.bvh"
    save_motion(other, clip)
    subject, _ = demo_subject()
    model, _ = build(subject, library="biped")
    lam = tmp_path / "m.lam"
    save_bundle(to_bundle(model), lam)
    # the bundle's bones, side by side with the clip's
    assert main(["motion", "map", str(clip), str(lam)]) == 0
    row = next(r for r in capsys.readouterr().out.splitlines() if r.startswith("*leftUpperArm"))
    assert row.split()[1:] == ["LeftShoulder", "LeftArm"]
    outs = []
    for extra in ([], ["--lock-feet"]):
        out = tmp_path / f"a{len(extra)}.pc2"
        assert main(["animate", str(lam), str(clip), "--scale", "cmu", "-o", str(out), *extra]) == 0
        text = capsys.readouterr().out
        assert "on the floor" in text
        outs.append(float(text.split("feet slide ")[1].split()[0]))
    assert outs[1] < 0.5 * outs[0]  # locking the feet stops most of the sliding
    # a map file is used: the left hand driven by the clip's elbow moves the left
    # hand only (the CLI takes the same file)
    m = tmp_path / "map.json"
    m.write_text(json.dumps({"leftHand": "LeftElbow"}))
    auto = rt.retarget(other, model.skeleton).joint_positions()
    mapped = rt.retarget(other, model.skeleton, m).joint_positions()
    moved = np.abs(mapped - auto).max(axis=(0, 2)) > 1e-9
    assert {model.skeleton.names[j] for j in np.flatnonzero(moved)} <= {
        "LeftHand",
        "LeftHand_end",
    }
    assert moved.any()
    out = tmp_path / "b.pc2"
    assert (
        main(["animate", str(lam), str(clip), "--scale", "cmu", "-o", str(out), "--map", str(m)])
        == 0
    )
    capsys.readouterr()
    # a clip without a left forearm is refused in one line naming the bones
    cut = tmp_path / "cut.bvh"
    save_motion(_prune(short, "LeftForeArm"), cut)
    assert (
        main(["animate", str(lam), str(cut), "--scale", "cmu", "-o", str(tmp_path / "c.pc2")]) == 1
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "leftLowerArm" in err[0] and "--map" in err[0]
    assert not (tmp_path / "c.pc2").exists()
