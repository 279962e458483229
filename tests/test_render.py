"""Renders checked by content: pixels covered, depth order, texture lookup, the
diagnostics' colours (paper fig. 9 on a bunny inside a cube), contact sheets, the
``layeranim render`` command."""

from __future__ import annotations

import numpy as np
import pytest
from tests.conftest import need

import layeranim_rs as la
from layeranim_rs import render as R
from layeranim_rs.cli import main

CUBE = ([-1.0, -1.0, -1.0], [1.0, 1.0, 1.0])
WHITE = (255, 255, 255, 255)


def square(s: float, z: float) -> la.TriMesh:
    v = np.array([[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], np.float32)
    return la.TriMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32))


def sphere(n: int = 24) -> la.TriMesh:
    th, ph = np.meshgrid(np.linspace(0, np.pi, n + 1), np.linspace(0, 2 * np.pi, 2 * n + 1)[:-1])
    v = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], -1)
    v = v.transpose(1, 0, 2).reshape(-1, 3).astype(np.float32)
    m = 2 * n
    f = []
    for i in range(n):
        for j in range(m):
            a, b = i * m + j, i * m + (j + 1) % m
            f += [[a, b + m, a + m], [a, b, b + m]]
    return la.TriMesh(v, np.array(f, np.uint32))


def flat(mesh: la.TriMesh, **kw: object) -> np.ndarray:
    args: dict[str, object] = dict(
        view="front", size=(100, 100), bounds=CUBE, margin=0.0, supersample=1, background=WHITE
    )
    args.update(kw)
    return R.render_image(mesh, **args)  # type: ignore[arg-type]


def test_unit_square_covers_exactly_the_expected_pixels():
    red = np.array([[255, 0, 0], [255, 0, 0]], np.uint8)
    img = flat(square(0.5, 0.0), colors=red, per="face")
    assert img.shape == (100, 100, 4) and img.dtype == np.uint8
    covered = (img[..., :3] == [255, 0, 0]).all(-1)
    expected = np.zeros((100, 100), bool)
    expected[25:75, 25:75] = True  # 50 px per unit: x, y in [-0.5, 0.5] → pixels 25..74
    assert (covered == expected).all()
    assert (img[~expected] == WHITE).all()


def test_views_see_the_expected_side():
    # a square facing +x is seen edge-on from the front and fully from the side
    v = np.array(
        [[0.5, -0.5, -0.5], [0.5, -0.5, 0.5], [0.5, 0.5, 0.5], [0.5, 0.5, -0.5]], np.float32
    )
    m = la.TriMesh(v, np.array([[0, 1, 2], [0, 2, 3]], np.uint32))
    colors = np.full((2, 3), 9, np.uint8)
    side = flat(m, view="side", colors=colors, per="face")
    assert ((side[..., 0] == 9).sum()) == 50 * 50
    front = flat(m, view="front", colors=colors, per="face")
    assert (front[..., 0] == 9).sum() == 0


def test_near_surface_hides_far_one():
    far, near = square(0.5, -0.5), square(0.25, 0.5)
    v = np.concatenate([near.vertices, far.vertices])
    f = np.concatenate([near.faces, far.faces + 4]).astype(np.uint32)
    both = la.TriMesh(v, f)
    colors = np.array([[0, 0, 255]] * 2 + [[255, 0, 0]] * 2, np.uint8)
    img = flat(both, colors=colors, per="face")
    assert tuple(img[50, 50, :3]) == (0, 0, 255)
    assert tuple(img[50, 30, :3]) == (255, 0, 0)


def test_texture_lookup(tmp_path):
    tex = np.zeros((2, 2, 4), np.uint8)
    tex[..., 3] = 255
    tex[0, 0, :3], tex[0, 1, :3] = (255, 0, 0), (0, 255, 0)  # top row: v = 1
    tex[1, 0, :3], tex[1, 1, :3] = (0, 0, 255), (255, 255, 0)
    R.save_png(tex, tmp_path / "t.png")
    loaded = R.load_texture(tmp_path / "t.png")
    assert (loaded == tex).all()
    sq = square(0.5, 0.0)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    m = la.TriMesh(sq.vertices, sq.faces, uvs=uv, uv_faces=sq.faces)
    img = flat(m, texture=tmp_path / "t.png", shading="unlit")
    assert tuple(img[37, 37, :3]) == (255, 0, 0)
    assert tuple(img[37, 62, :3]) == (0, 255, 0)
    assert tuple(img[62, 37, :3]) == (0, 0, 255)
    assert tuple(img[62, 62, :3]) == (255, 255, 0)


def test_skeleton_overlay_drawn_on_top():
    sk = {"names": ["a", "b"], "parents": [-1, 0], "positions": [[-0.9, 0, 0], [0.9, 0, 0]]}
    img = flat(square(0.5, 0.0), skeleton=sk, line_color=(0, 200, 0, 255), point_radius=0)
    assert tuple(img[50, 50, :3]) == (0, 200, 0)  # over the square
    assert tuple(img[50, 10, :3]) == (0, 200, 0)  # beside it
    assert tuple(img[20, 50, :3]) == (255, 255, 255)


def test_label_colors_distinct_and_minus_one_black():
    c = R.label_colors(np.arange(-1, 200))
    assert c.shape == (201, 3) and c.dtype == np.uint8
    assert tuple(c[0]) == (0, 0, 0)
    assert len({tuple(x) for x in c[1:]}) == 200
    assert (R.label_colors(np.array([7, 7])) == c[8]).all()
    with pytest.raises(ValueError, match="integer"):
        R.label_colors(np.array([0.5]))


def test_scalar_colors_ramp():
    c = R.scalar_colors(np.array([0.0, 0.5, 1.0, np.nan]))
    assert tuple(c[0]) == (68, 1, 84) and tuple(c[2]) == (253, 231, 37)
    assert tuple(c[3]) == (128, 128, 128)
    assert c[1].tolist() == [33, 145, 140]


def test_fig9_bunny_on_a_cube_shows_twelve_colours(shared_data):
    from tests.test_mapping import cube_around

    bunny = la.load_mesh(need(shared_data / "bunny_reference" / "bun_zipper_res2.ply"))
    # the real point-to-surface mapping onto the 12-triangle cube (paper fig. 9)
    binding = la.SurfaceBinding.bind(bunny, cube_around(bunny.vertices))
    labels = binding.faces.astype(np.int64)
    assert set(labels.tolist()) == set(range(12))
    # the core's fig. 9 colouring (one rule for `map`, the demo and the viewer): a
    # face all of whose vertices map to one control triangle takes its colour, a face
    # across two is black
    colors = binding.face_colours(bunny)
    black = (0, 0, 0)
    palette = {tuple(int(v) for v in x) for x in colors}
    seen: set[tuple[int, ...]] = set()
    for view in ("front", "back", "left", "right", "top", "bottom"):
        img = R.render_image(bunny, view=view, size=(160, 160), colors=colors, supersample=1)
        px = {tuple(p) for p in img[..., :3].reshape(-1, 3)} - {R.BACKGROUND[:3]}
        assert px <= palette, "an unlit label picture holds only label colours"
        seen |= px
    assert len(seen - {black}) == 12


def test_contact_sheet_layout_and_labels():
    frames = [np.full((30, 40, 4), 10 * i, np.uint8) for i in range(5)]
    for f in frames:
        f[..., 3] = 255
    sheet = R.contact_sheet(frames, labels=[f"f{i}" for i in range(5)], columns=3, pad=6)
    assert sheet.shape == (6 + 2 * (30 + 18 + 6), 6 + 3 * (40 + 6), 4)
    assert (sheet[6:36, 6:46, :3] == 0).all()  # frame 0 in place
    assert (sheet[6:36, 52:92, :3] == 10).all()  # frame 1 beside it
    label_row = sheet[36:54, 6:46, :3]
    assert (label_row < 128).any(), "the label is drawn"
    with pytest.raises(ValueError, match="frame 1"):
        R.contact_sheet([frames[0], np.zeros((3, 3, 4), np.uint8)])


def test_render_frames_uses_one_camera_for_all_frames():
    m = square(0.5, 0.0)
    shifted = [m.vertices + np.float32([dx, 0, 0]) for dx in (0.0, 1.0)]
    sheet = R.render_frames(
        m, vertex_frames=shifted, size=(80, 40), columns=2, shading="unlit", base_color=(9, 9, 9)
    )
    left = sheet[6:46, 6:86, 0] == 9
    right = sheet[6:46, 92:172, 0] == 9
    cols_l, cols_r = np.nonzero(left.any(0))[0], np.nonzero(right.any(0))[0]
    assert cols_r.min() > cols_l.min() + 10, "the moved frame is drawn further right"
    assert left.sum() == right.sum()


def test_spot_textured_render(shared_data):
    spot = la.load_mesh(need(shared_data / "spot" / "spot_triangulated.obj"))
    tex = shared_data / "spot" / "spot_texture.png"
    img = R.render_image(spot, view=(-145, 18), size=(200, 150), texture=tex)
    body = img[..., :3][(img[..., :3] != R.BACKGROUND[:3]).any(-1)]
    assert len(body) > 0.1 * 200 * 150
    # the texture's black patches and pink muzzle appear
    assert (body.max(1) < 80).sum() > 100
    assert ((body[:, 0] > 180) & (body[:, 2] < 150)).sum() > 20


def test_bad_arguments_raise():
    m = square(0.5, 0.0)
    with pytest.raises(la.InvalidInputError, match="unknown view"):
        R.render_image(m, view="diagonal")
    with pytest.raises(ValueError, match="rows"):
        R.render_image(m, colors=np.zeros((3, 3), np.uint8))
    with pytest.raises(la.InvalidInputError, match="supersample"):
        R.render_image(m, supersample=0)
    with pytest.raises(ValueError, match="WIDTHxHEIGHT"):
        R.parse_size("big")


def test_cli_render_views_and_motion_sheet(tmp_path, capsys):
    la.save_mesh(sphere(), tmp_path / "x.ply")
    out = tmp_path / "s.png"
    assert (
        main(
            [
                "render",
                str(tmp_path / "x.ply"),
                "--view",
                "front,side,top",
                "--size",
                "64x48",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (6 + 3 * 70, 6 + 48 + 18 + 6)
    motion = {
        "fps": 10,
        "parents": [-1, 0],
        "frames": [[[0, -1, 0], [0, y, 0]] for y in (0.0, 0.5, 1.0, 1.5)],
    }
    mp = tmp_path / "m.json"
    mp.write_text(__import__("json").dumps(motion))
    out2 = tmp_path / "m.png"
    argv = [
        "render",
        str(tmp_path / "x.ply"),
        "--motion",
        str(mp),
        "--frames",
        "0:4:2",
        "-o",
        str(out2),
    ]
    assert main([*argv, "--size", "50x40", "--color-by", "normal"]) == 0
    with Image.open(out2) as im:
        assert im.size == (6 + 2 * 56, 6 + 40 + 18 + 6)
    assert "2 frames" in capsys.readouterr().out
    assert (
        main(["render", str(tmp_path / "x.ply"), "--color-by", "attribute", "nope", "-o", str(out)])
        == 1
    )
    assert "no vertex attribute" in capsys.readouterr().err


def test_cli_render_real_data_textured_and_by_confidence(shared_data, tmp_path):
    from PIL import Image

    spot = need(shared_data / "spot" / "spot_triangulated.obj")
    tex = shared_data / "spot" / "spot_texture.png"
    out = tmp_path / "spot.png"
    argv = ["render", str(spot), "--texture", str(tex), "--view=-145,18", "--perspective"]
    assert main([*argv, "--size", "160x120", "-o", str(out)]) == 0
    with Image.open(out) as im:
        px = np.asarray(im.convert("RGB")).reshape(-1, 3)
    assert (px.max(1) < 80).sum() > 50, "the texture's black patches show"
    bunny = need(shared_data / "bunny_reference" / "bun_zipper_res4.ply")
    out2 = tmp_path / "conf.png"
    argv = ["render", str(bunny), "--color-by", "attribute", "confidence", "--shading", "unlit"]
    assert main([*argv, "--size", "120x120", "--supersample", "1", "-o", str(out2)]) == 0
    with Image.open(out2) as im:
        px = {tuple(p) for p in np.asarray(im.convert("RGB")).reshape(-1, 3)}
    assert len(px - {R.BACKGROUND[:3]}) > 20, "many confidence levels"
    body = np.array(sorted(px - {R.BACKGROUND[:3]}))
    # both halves of the ramp appear: low confidence (blue-purple) and high (green-yellow)
    assert (body[:, 1] < 110).any() and (body[:, 1] > 170).any()


def test_face_labels_never_blend_and_segment_colours():
    faces = np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4]], np.uint32)
    labels = np.array([5, 5, 7, 7, -1])
    # two or three corners agree → that label; all differ → the first corner's
    assert R.face_labels_from_vertex_labels(faces, labels).tolist() == [5, 7, 7]
    ctrl = la.TriMesh(np.zeros((5, 3), np.float32) + np.arange(5)[:, None], faces)
    c = R.segment_colors(ctrl, np.array([-1, -1, -1, 2, 2]))
    assert c.shape == (3, 3) and (c[0] == 0).all() and (c[1] == 0).all()
    assert (c[2] == R.label_colors(np.array([2]))[0]).all()
    with pytest.raises(ValueError, match="shape"):
        R.segment_colors(ctrl, np.array([0, 1]))


def test_cli_skeleton_on_top_or_depth_tested(tmp_path):
    from PIL import Image

    la.save_mesh(sphere(), tmp_path / "x.ply")
    sk = tmp_path / "s.json"
    # a segment from above the sphere, through its centre, to below it
    sk.write_text('{"names": ["a", "b"], "parents": [-1, 0], "positions": [[0, 3, 0], [0, -3, 0]]}')
    out = tmp_path / "o.png"
    base = ["render", str(tmp_path / "x.ply"), "--size", "60x60", "--supersample", "1"]
    base += ["--skeleton", str(sk), "--shading", "unlit", "-o", str(out)]
    for hidden in (False, True):
        assert main([*base, "--skeleton-depth-test"] if hidden else base) == 0
        with Image.open(out) as im:
            centre = np.asarray(im.convert("RGB"))[30, 30].tolist()
        # the line colour (30, 30, 30) over the sphere, or the sphere's base colour
        assert centre == ([196, 200, 210] if hidden else [30, 30, 30])


def test_render_and_pages_open_a_bundle(shared_data, tmp_path):
    from PIL import Image

    from layeranim_rs.cli import build_parser
    from layeranim_rs.commands.fit import build_session
    from layeranim_rs.io.texture import Texture
    from layeranim_rs.pipeline.bundle import Bundle, save_bundle

    spot = la.load_mesh(need(shared_data / "spot" / "spot_triangulated.obj"))
    control = la.load_mesh(shared_data / "spot" / "spot_control_mesh.obj")
    skeleton = {
        "joints": [
            {"name": "hips", "parent": None, "offset": [0, 0.1, 0.5]},
            {"name": "head", "parent": "hips", "offset": [0, 0.3, -1.0]},
        ]
    }
    tex = Texture.from_file(shared_data / "spot" / "spot_texture.png")
    save_bundle(
        Bundle(highres=spot, texture=tex, control=control, skeleton=skeleton), tmp_path / "s.lam"
    )
    out = tmp_path / "b.png"
    argv = ["render", str(tmp_path / "s.lam"), "--view", "side", "--size", "160x120"]
    assert main([*argv, "--supersample", "1", "-o", str(out)]) == 0
    with Image.open(out) as im:
        px = np.asarray(im.convert("RGB")).reshape(-1, 3)
    assert (px.max(1) < 80).sum() > 50, "the bundle's texture"
    assert ((px == [30, 30, 30]).all(1)).sum() > 20, "the bundle's skeleton"
    args = build_parser().parse_args(["fit", str(tmp_path / "s.lam")])
    s = build_session(args)
    assert set(s.layers) == {"high-res", "control"}
    assert s.skeleton["names"] == ["hips", "head"] and s.like is not None
    np.testing.assert_allclose(s.skeleton["positions"][1], [0, 0.4, -0.5], atol=1e-12)
    assert s.save_to == tmp_path / "s.skeleton.json"
