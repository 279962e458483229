use super::*;

const RED: [u8; 3] = [255, 0, 0];
const BLUE: [u8; 3] = [0, 0, 255];

/// A square `[-s, s]²` at depth `z`, facing +z (two triangles).
fn square(s: f32, z: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    (
        vec![[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]],
        vec![[0, 1, 2], [0, 2, 3]],
    )
}

/// Front orthographic camera framing the cube [-1, 1]³ exactly: 50 px per unit at 100².
fn front_camera(projection: Projection) -> Camera {
    Camera::fit(
        [-1.0; 3],
        [1.0; 3],
        View::named("front").unwrap(),
        projection,
        100,
        100,
        0.0,
    )
    .unwrap()
}

fn unlit(cam: Camera) -> RenderOptions {
    RenderOptions {
        shading: Shading::Unlit,
        supersample: 1,
        ..RenderOptions::new(100, 100, cam)
    }
}

fn px(img: &Image, x: usize, y: usize) -> [u8; 4] {
    let o = (y * img.width + x) * 4;
    [
        img.rgba[o],
        img.rgba[o + 1],
        img.rgba[o + 2],
        img.rgba[o + 3],
    ]
}

#[test]
fn unit_square_covers_exactly_its_pixel_rectangle() {
    let (v, f) = square(0.5, 0.0);
    let colors = Colors::Face(vec![RED, RED]);
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: None,
    };
    let img = render(&scene, &unlit(front_camera(Projection::Orthographic))).unwrap();
    assert_eq!((img.width, img.height, img.rgba.len()), (100, 100, 40000));
    for y in 0..100 {
        for x in 0..100 {
            let inside = (25..75).contains(&x) && (25..75).contains(&y);
            let want = if inside {
                [255, 0, 0, 255]
            } else {
                [255, 255, 255, 255]
            };
            assert_eq!(px(&img, x, y), want, "pixel ({x}, {y})");
        }
    }
}

#[test]
fn near_triangle_hides_far_one_in_either_order() {
    let (mut v, mut f) = square(0.5, -0.5); // far (the camera is on +z)
    let (v2, f2) = square(0.25, 0.5); // near
    v.extend(v2);
    f.extend(f2.iter().map(|t| t.map(|i| i + 4)));
    for order in [false, true] {
        let (faces, colors) = if order {
            (
                vec![f[2], f[3], f[0], f[1]],
                Colors::Face(vec![BLUE, BLUE, RED, RED]),
            )
        } else {
            (f.clone(), Colors::Face(vec![RED, RED, BLUE, BLUE]))
        };
        for projection in [
            Projection::Orthographic,
            Projection::Perspective { fov_y_deg: 30.0 },
        ] {
            let scene = Scene {
                vertices: &v,
                faces: &faces,
                normals: None,
                uvs: None,
                colors: &colors,
                texture: None,
                overlay: None,
            };
            let cam = front_camera(projection);
            let img = render(&scene, &unlit(cam)).unwrap();
            assert_eq!(px(&img, 50, 50), [0, 0, 255, 255], "centre: near (blue)");
            // a pixel inside the far square but outside the near one
            let f = cam.focal(100);
            let near_edge = cam.project(DVec3::new(-0.25, 0.0, 0.5), 100, 100, f).x;
            let far_edge = cam.project(DVec3::new(-0.5, 0.0, -0.5), 100, 100, f).x;
            assert!(near_edge - far_edge > 3.0, "{far_edge} .. {near_edge}");
            let far_only = (((near_edge + far_edge) * 0.5) as usize, 50);
            assert_eq!(px(&img, far_only.0, far_only.1), [255, 0, 0, 255]);
        }
    }
}

#[test]
fn texture_lookup_maps_uv_quadrants() {
    let (v, f) = square(0.5, 0.0);
    let uv = vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
    // 2×2 texture, row 0 = top (v = 1)
    let tex = Texture {
        width: 2,
        height: 2,
        rgba: vec![
            255, 0, 0, 255, /* top-left */ 0, 255, 0, 255, /* top-right */
            0, 0, 255, 255, /* bottom-left */ 255, 255, 0, 255, /* bottom-right */
        ],
    };
    let colors = Colors::None;
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: Some((&uv, &f)),
        colors: &colors,
        texture: Some(&tex),
        overlay: None,
    };
    let img = render(&scene, &unlit(front_camera(Projection::Orthographic))).unwrap();
    // pixel 37 has centre 37.5 → u (or 1 − v) = 0.25 exactly: a texel centre
    assert_eq!(px(&img, 37, 37), [255, 0, 0, 255]);
    assert_eq!(px(&img, 62, 37), [0, 255, 0, 255]);
    assert_eq!(px(&img, 37, 62), [0, 0, 255, 255]);
    assert_eq!(px(&img, 62, 62), [255, 255, 0, 255]);
}

/// A UV sphere of `n` rings, radius 0.8.
fn sphere(n: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut v = Vec::new();
    let mut f = Vec::new();
    for i in 0..=n {
        let th = std::f32::consts::PI * i as f32 / n as f32;
        for j in 0..2 * n {
            let ph = std::f32::consts::PI * j as f32 / n as f32;
            v.push([
                0.8 * th.sin() * ph.cos(),
                0.8 * th.cos(),
                0.8 * th.sin() * ph.sin(),
            ]);
        }
    }
    let m = 2 * n as u32;
    for i in 0..n as u32 {
        for j in 0..m {
            let (a, b) = (i * m + j, i * m + (j + 1) % m);
            f.push([a, b + m, a + m]);
            f.push([a, b, b + m]);
        }
    }
    (v, f)
}

#[test]
fn one_thread_and_several_give_identical_bytes() {
    let (v, f) = sphere(40);
    let colors = Colors::Vertex(
        v.iter()
            .map(|p| {
                [
                    (p[0] * 100.0 + 128.0) as u8,
                    90,
                    (p[1] * 100.0 + 128.0) as u8,
                ]
            })
            .collect(),
    );
    let overlay = Overlay {
        points: vec![[0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.5, 1.0, 0.3]],
        segments: vec![[0, 1], [1, 2]],
        line_color: [20, 20, 20, 255],
        point_color: [250, 200, 0, 255],
        line_width: 3.0,
        point_radius: 5.0,
        on_top: true,
    };
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: Some(&overlay),
    };
    let cam = Camera::fit(
        [-1.0; 3],
        [1.0; 3],
        View {
            azimuth_deg: 30.0,
            elevation_deg: 20.0,
        },
        Projection::Perspective { fov_y_deg: 35.0 },
        160,
        120,
        0.05,
    )
    .unwrap();
    let opts = RenderOptions::new(160, 120, cam);
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| render(&scene, &opts).unwrap());
    let many = rayon::ThreadPoolBuilder::new()
        .num_threads(4)
        .build()
        .unwrap()
        .install(|| render(&scene, &opts).unwrap());
    assert_eq!(one, many);
    // something was drawn, and it is shaded (more than a handful of distinct colours)
    let mut distinct: Vec<[u8; 4]> = one
        .rgba
        .chunks(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    distinct.sort();
    distinct.dedup();
    assert!(distinct.len() > 100, "{} colours", distinct.len());
}

#[test]
fn smooth_shading_is_brightest_facing_the_light() {
    let (v, f) = sphere(40);
    let colors = Colors::None;
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: None,
    };
    let mut opts = RenderOptions::new(100, 100, front_camera(Projection::Orthographic));
    opts.light = [0.0, 0.0, 1.0];
    opts.base_color = [200, 200, 200];
    opts.supersample = 1;
    let img = render(&scene, &opts).unwrap();
    let centre = px(&img, 50, 50)[0];
    let rim = px(&img, 50 + 37, 50)[0];
    assert_eq!(
        centre, 200,
        "facing the light: ambient + diffuse saturate at the base colour"
    );
    assert!(rim < centre, "rim {rim} darker than centre {centre}");
}

#[test]
fn overlay_on_top_or_hidden_behind_the_surface() {
    let (v, f) = square(0.5, 0.0);
    let colors = Colors::Face(vec![RED, RED]);
    // a horizontal segment behind the square
    let mut overlay = Overlay {
        points: vec![[-0.9, 0.0, -0.5], [0.9, 0.0, -0.5]],
        segments: vec![[0, 1]],
        line_color: [0, 255, 0, 255],
        point_color: [0, 0, 0, 255],
        line_width: 2.0,
        point_radius: 0.0,
        on_top: true,
    };
    for on_top in [true, false] {
        overlay.on_top = on_top;
        let scene = Scene {
            vertices: &v,
            faces: &f,
            normals: None,
            uvs: None,
            colors: &colors,
            texture: None,
            overlay: Some(&overlay),
        };
        let img = render(&scene, &unlit(front_camera(Projection::Orthographic))).unwrap();
        let over_square = px(&img, 50, 50);
        let outside = px(&img, 10, 50);
        assert_eq!(outside, [0, 255, 0, 255], "visible where nothing covers it");
        if on_top {
            assert_eq!(over_square, [0, 255, 0, 255]);
        } else {
            assert_eq!(over_square, [255, 0, 0, 255]);
        }
    }
}

#[test]
fn supersampling_antialiases_edges_and_keeps_interiors() {
    let (v, f) = sphere(30);
    let colors = Colors::Face(vec![RED; f.len()]);
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: None,
    };
    let mut opts = unlit(front_camera(Projection::Orthographic));
    opts.supersample = 4;
    let img = render(&scene, &opts).unwrap();
    assert_eq!(px(&img, 50, 50), [255, 0, 0, 255]);
    assert_eq!(px(&img, 2, 2), [255, 255, 255, 255]);
    let partial = img
        .rgba
        .chunks(4)
        .filter(|c| c[0] == 255 && c[1] > 0 && c[1] < 255)
        .count();
    assert!(partial > 50, "{partial} blended edge pixels");
}

#[test]
fn bad_input_is_an_error_naming_the_array() {
    let (v, f) = square(0.5, 0.0);
    let colors = Colors::Face(vec![RED]);
    let scene = Scene {
        vertices: &v,
        faces: &f,
        normals: None,
        uvs: None,
        colors: &colors,
        texture: None,
        overlay: None,
    };
    let cam = front_camera(Projection::Orthographic);
    let e = render(&scene, &unlit(cam)).unwrap_err();
    assert!(e.to_string().contains("face colors"), "{e}");
    let colors = Colors::None;
    let bad = [[0, 1, 9]];
    let scene = Scene {
        faces: &bad,
        colors: &colors,
        ..scene
    };
    assert!(matches!(
        render(&scene, &unlit(cam)),
        Err(Error::IndexOutOfRange {
            row: 0,
            index: 9,
            ..
        })
    ));
    let mut o = unlit(cam);
    o.supersample = 0;
    assert!(render(&Scene { faces: &f, ..scene }, &o).is_err());
}
