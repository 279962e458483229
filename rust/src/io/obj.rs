//! Wavefront OBJ reading (through tobj) and writing: positions, texture coordinates
//! with their own per-corner index, per-vertex normals, vertex colours, face groups
//! (`g`/`o`), the material library, material name and diffuse texture (`map_Kd`).
//!
//! Based on: the Wavefront OBJ and MTL format descriptions (Paul Bourke's copies);
//! tobj does the parsing. This is the only file that names tobj.
//!
//! Index layout. tobj re-indexes vertices per model in order of first use (and drops
//! unused ones), and splits models at every `g`, `o` and `usemtl`. To keep the file's
//! own vertex, texture-coordinate and normal order (skin weights and landmark lists
//! refer to it), the reader hands tobj a pre-scanned copy of the text: every `g`,
//! `o`, `usemtl` and `l` line removed (their effect is recorded by the pre-scan) and,
//! first, one point statement `f i/i/i` per index, so that first use is file order
//! and one model holds everything. Those leading points are dropped from the result.
//! Polygons are fan-triangulated by tobj (`triangulate: true`, never
//! `single_index`, which would split vertices at UV seams).

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::error::{Error, Result};
use crate::mesh::{Attribute, TriMesh, TriMeshParts};

/// A loaded OBJ and what the reader had to report (dropped normals, a material
/// library that could not be read, …); the mesh is usable either way.
#[derive(Debug, Clone)]
pub struct ObjLoad {
    /// the mesh (all objects and groups merged; `face_groups` tells them apart)
    pub mesh: TriMesh,
    /// human-readable notes about data that was dropped or could not be resolved
    pub notes: Vec<String>,
}

fn parse_err(path: &str, line: usize, message: impl Into<String>) -> Error {
    Error::Parse {
        path: path.to_string(),
        line,
        offset: None,
        message: message.into(),
    }
}

/// Largest material library (`.mtl`) read beside an OBJ, in bytes. Real ones are
/// a few kB; the cap keeps a hostile `mtllib` (a device, a huge file) from
/// exhausting memory.
pub const MAX_MTL_BYTES: u64 = 16 << 20;

/// Read a side file (`name`, as written in the asset) of the asset in folder `dir`:
/// a relative path with no `..`, resolving (symlinks followed) inside `dir`, a
/// regular file of at most `cap` bytes. The error says which rule was broken.
pub fn read_side_file(dir: &Path, name: &Path, cap: u64) -> std::result::Result<Vec<u8>, String> {
    use std::io::Read as _;
    let shown = name.display();
    if name.is_absolute()
        || name.components().any(|c| {
            !matches!(
                c,
                std::path::Component::Normal(_) | std::path::Component::CurDir
            )
        })
    {
        return Err(format!(
            "'{shown}' is not a plain relative path inside the asset's folder"
        ));
    }
    let root = std::fs::canonicalize(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    })
    .map_err(|e| format!("folder of '{shown}': {e}"))?;
    let full = std::fs::canonicalize(root.join(name)).map_err(|e| format!("'{shown}': {e}"))?;
    if !full.starts_with(&root) {
        return Err(format!("'{shown}' leads outside the asset's folder"));
    }
    let meta = std::fs::metadata(&full).map_err(|e| format!("'{shown}': {e}"))?;
    if !meta.is_file() {
        return Err(format!("'{shown}' is not a regular file"));
    }
    if meta.len() > cap {
        return Err(format!(
            "'{shown}' is {} bytes, more than the {cap}-byte limit",
            meta.len()
        ));
    }
    let f = std::fs::File::open(&full).map_err(|e| format!("'{shown}': {e}"))?;
    let mut out = Vec::with_capacity(meta.len() as usize);
    // take(cap + 1): a file that grows while being read is still bounded
    f.take(cap + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("'{shown}': {e}"))?;
    if out.len() as u64 > cap {
        return Err(format!("'{shown}' is more than the {cap}-byte limit"));
    }
    Ok(out)
}

/// `name` as one OBJ/MTL token run: control characters (line breaks first of all)
/// become `_`, so a name can never start a statement of its own; an empty name
/// becomes `_` (`g` alone would mean the default group).
pub fn obj_safe_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| if c.is_control() { '_' } else { c })
        .collect();
    let s = s.trim().to_string();
    if s.is_empty() {
        "_".into()
    } else {
        s
    }
}

/// Read an OBJ file (`path`); its `mtllib` is looked up beside it.
pub fn load_obj(path: &Path) -> Result<ObjLoad> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, &e))?;
    let shown = path.display().to_string();
    let text = match String::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            let line = e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count() + 1;
            return Err(Error::Parse {
                path: shown,
                line,
                offset: Some(at as u64),
                message: "not UTF-8 text (an OBJ file is text)".into(),
            });
        }
    };
    parse_obj(&text, &shown, path.parent())
}

/// What the pre-scan learnt about the file.
#[derive(Default)]
struct Scan {
    nv: usize,
    nvt: usize,
    nvn: usize,
    /// triangles per face line, in order, with the face's group
    face_groups: Vec<u32>,
    group_names: Vec<String>,
    has_groups: bool,
    materials_used: Vec<String>,
    mtllibs: Vec<String>,
    faces_with_vt: usize,
    faces_with_vn: usize,
    face_lines: usize,
    dropped_small: usize,
    dropped_lines: usize,
}

fn first_word(line: &str) -> (&str, &str) {
    let t = line.trim_start();
    match t.find(|c: char| c.is_ascii_whitespace()) {
        Some(i) => (&t[..i], t[i..].trim()),
        None => (t, ""),
    }
}

/// Parse OBJ `text`; `path` names it in messages, `dir` is where `mtllib` files are
/// looked for (`None`: materials are not loaded).
pub fn parse_obj(text: &str, path: &str, dir: Option<&Path>) -> Result<ObjLoad> {
    if text.trim().is_empty() {
        return Err(parse_err(
            path,
            0,
            "the file is empty (no vertices, no faces)",
        ));
    }
    let mut s = Scan::default();
    let mut group_index: HashMap<String, u32> = HashMap::new();
    let mut current: Option<u32> = None;
    let mut body = String::with_capacity(text.len());
    for line in text.lines() {
        let (w, rest) = first_word(line);
        match w {
            "v" => s.nv += 1,
            "vt" => s.nvt += 1,
            "vn" => s.nvn += 1,
            "f" => {
                let mut toks = rest.split_ascii_whitespace();
                let first = toks.next();
                let n = first.map_or(0, |_| 1 + toks.count());
                if n < 3 {
                    s.dropped_small += 1;
                    continue;
                }
                s.face_lines += 1;
                if let Some(t) = first {
                    let mut parts = t.split('/');
                    parts.next();
                    if parts.next().is_some_and(|p| !p.is_empty()) {
                        s.faces_with_vt += 1;
                    }
                    if parts.next().is_some_and(|p| !p.is_empty()) {
                        s.faces_with_vn += 1;
                    }
                }
                let g = match current {
                    Some(g) => g,
                    None => {
                        let g = *group_index.entry("default".into()).or_insert_with(|| {
                            s.group_names.push("default".into());
                            (s.group_names.len() - 1) as u32
                        });
                        current = Some(g);
                        g
                    }
                };
                s.face_groups.extend(std::iter::repeat_n(g, n - 2));
            }
            "g" | "o" => {
                s.has_groups = true;
                let name = if rest.is_empty() { "default" } else { rest };
                let g = *group_index.entry(name.to_string()).or_insert_with(|| {
                    s.group_names.push(name.to_string());
                    (s.group_names.len() - 1) as u32
                });
                current = Some(g);
                continue;
            }
            "usemtl" => {
                if !rest.is_empty() && !s.materials_used.iter().any(|m| m == rest) {
                    s.materials_used.push(rest.to_string());
                }
                continue;
            }
            "mtllib" => {
                if !rest.is_empty() {
                    s.mtllibs.push(rest.to_string());
                }
            }
            "l" => {
                s.dropped_lines += 1;
                continue;
            }
            _ => continue,
        }
        body.push_str(line);
        body.push('\n');
    }
    if !text.ends_with('\n') {
        // A file cut inside its last face statement: name it rather than drop it.
        let (n, last) = text.lines().enumerate().last().unwrap_or((0, ""));
        let (w, rest) = first_word(last);
        if w == "f" && rest.split_ascii_whitespace().count() < 3 {
            return Err(parse_err(
                path,
                n + 1,
                format!(
                    "the file ends inside a face ('{}'): truncated?",
                    last.trim()
                ),
            ));
        }
    }
    if s.nv == 0 {
        return Err(parse_err(
            path,
            0,
            "no vertices ('v' lines): not an OBJ mesh, or an empty one",
        ));
    }
    let mut notes = Vec::new();
    let use_vt = s.nvt > 0 && s.face_lines > 0 && s.faces_with_vt == s.face_lines;
    let use_vn = s.nvn > 0 && s.face_lines > 0 && s.faces_with_vn == s.face_lines;
    if s.nvt > 0 && s.faces_with_vt > 0 && !use_vt {
        notes.push(format!(
            "{} of {} faces have texture coordinates; UVs dropped (they must be on every face)",
            s.faces_with_vt, s.face_lines
        ));
    }
    if s.nvn > 0 && s.faces_with_vn > 0 && !use_vn {
        notes.push(format!(
            "{} of {} faces have normals; normals dropped",
            s.faces_with_vn, s.face_lines
        ));
    }
    if s.dropped_small > 0 {
        notes.push(format!(
            "{} face statements with fewer than 3 vertices (points, lines) ignored",
            s.dropped_small
        ));
    }
    if s.dropped_lines > 0 {
        notes.push(format!(
            "{} polyline ('l') statements ignored",
            s.dropped_lines
        ));
    }

    // One point per index first, so tobj's first-use order is the file's order.
    let k =
        s.nv.max(if use_vt { s.nvt } else { 0 })
            .max(if use_vn { s.nvn } else { 0 });
    let mut input = String::with_capacity(body.len() + k * 24);
    for i in 1..=k {
        let _ = write!(input, "f {}", i.min(s.nv));
        match (use_vt, use_vn) {
            (true, true) => {
                let _ = write!(input, "/{}/{}", i.min(s.nvt), i.min(s.nvn));
            }
            (true, false) => {
                let _ = write!(input, "/{}", i.min(s.nvt));
            }
            (false, true) => {
                let _ = write!(input, "//{}", i.min(s.nvn));
            }
            (false, false) => {}
        }
        input.push('\n');
    }
    input.push_str(&body);
    drop(body);

    // `..Default::default()` stays: tobj's optional features add fields.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: false,
        ignore_lines: true,
        ..Default::default()
    };
    // tobj never opens a file itself: the material library is read here, capped,
    // and handed over as bytes (`mtllib /dev/zero` would otherwise read forever)
    let side_note: std::cell::RefCell<Option<String>> = Default::default();
    let loaded = tobj::load_obj_buf(&mut input.as_bytes(), &options, |p| match dir {
        Some(d) => match read_side_file(d, p, MAX_MTL_BYTES) {
            Ok(bytes) => tobj::load_mtl_buf(&mut bytes.as_slice()),
            Err(why) => {
                side_note.borrow_mut().get_or_insert(why);
                Err(tobj::LoadError::OpenFileFailed)
            }
        },
        None => Err(tobj::LoadError::OpenFileFailed),
    });
    drop(input);
    let (models, materials) = match loaded {
        Ok(r) => r,
        Err(e) => return Err(locate(text, path, e)),
    };
    if models.len() != 1 {
        return Err(parse_err(
            path,
            0,
            format!(
                "internal: expected one merged model, tobj gave {}",
                models.len()
            ),
        ));
    }
    let m = models.into_iter().next().expect("one model").mesh;
    if m.positions.len() != 3 * s.nv {
        return Err(parse_err(
            path,
            0,
            format!(
                "internal: {} positions read for {} 'v' lines",
                m.positions.len() / 3,
                s.nv
            ),
        ));
    }
    let skip = 3 * k;
    let corners = &m.indices[skip.min(m.indices.len())..];
    let faces: Vec<[u32; 3]> = corners
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    if faces.len() != s.face_groups.len() {
        return Err(parse_err(
            path,
            0,
            format!(
                "internal: {} triangles read, the pre-scan counted {}",
                faces.len(),
                s.face_groups.len()
            ),
        ));
    }
    let vertices: Vec<[f32; 3]> = m
        .positions
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    if let Some(row) = vertices
        .iter()
        .position(|v| !v.iter().all(|x| x.is_finite()))
    {
        return Err(parse_err(
            path,
            nth_line(text, "v", row),
            format!("vertex {} is not finite (NaN or infinity)", row + 1),
        ));
    }

    let (uvs, uv_faces) = if use_vt {
        let uvs: Vec<[f32; 2]> = m.texcoords.chunks_exact(2).map(|c| [c[0], c[1]]).collect();
        if let Some(row) = uvs
            .iter()
            .position(|t| !(t[0].is_finite() && t[1].is_finite()))
        {
            return Err(parse_err(
                path,
                nth_line(text, "vt", row),
                format!("texture coordinate {} is not finite", row + 1),
            ));
        }
        let t = &m.texcoord_indices[skip.min(m.texcoord_indices.len())..];
        let uvf: Vec<[u32; 3]> = t.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        (Some(uvs), Some(uvf))
    } else {
        (None, None)
    };

    let mut attributes = std::collections::BTreeMap::new();
    if use_vn {
        let ni = &m.normal_indices[skip.min(m.normal_indices.len())..];
        let mut of_vertex = vec![u32::MAX; s.nv];
        let mut consistent = true;
        for (&v, &n) in corners.iter().zip(ni) {
            let slot = &mut of_vertex[v as usize];
            if *slot == u32::MAX {
                *slot = n;
            } else if *slot != n {
                let (a, b) = (*slot as usize * 3, n as usize * 3);
                if m.normals[a..a + 3] != m.normals[b..b + 3] {
                    consistent = false;
                    break;
                }
            }
        }
        if consistent {
            // A vertex no face uses takes the normal of the same index (the usual
            // layout, and what `obj_dumps` writes), through its leading point.
            let lead = &m.normal_indices[..skip.min(m.normal_indices.len())];
            let mut data = vec![0.0f32; 3 * s.nv];
            for (v, &n) in of_vertex.iter().enumerate() {
                let n = if n == u32::MAX { lead[3 * v] } else { n };
                let a = n as usize * 3;
                data[3 * v..3 * v + 3].copy_from_slice(&m.normals[a..a + 3]);
            }
            if let Some(i) = data.iter().position(|x| !x.is_finite()) {
                return Err(parse_err(
                    path,
                    0,
                    format!("a normal used by vertex {} is not finite", i / 3 + 1),
                ));
            }
            attributes.insert("normal".to_string(), Attribute::F32 { cols: 3, data });
        } else {
            notes.push(
                "normals differ between the corners of a vertex (per-face normals); dropped — \
                 recompute them with vertex_normals()"
                    .into(),
            );
        }
    }
    if !m.vertex_color.is_empty() {
        if m.vertex_color.len() == 3 * s.nv {
            let data = m
                .vertex_color
                .iter()
                .map(|&c| (c.clamp(0.0, 1.0) * 255.0).round() as u8)
                .collect();
            attributes.insert("color".to_string(), Attribute::U8 { cols: 3, data });
        } else {
            notes.push("vertex colours are not on every vertex; dropped".into());
        }
    }

    let material_library = s.mtllibs.first().cloned();
    if s.mtllibs.len() > 1 {
        notes.push(format!(
            "{} material libraries; only '{}' is kept",
            s.mtllibs.len(),
            s.mtllibs[0]
        ));
    }
    let material_name = s.materials_used.first().cloned();
    if s.materials_used.len() > 1 {
        notes.push(format!(
            "{} materials used ({}); only the first is kept",
            s.materials_used.len(),
            s.materials_used.join(", ")
        ));
    }
    let mut texture = None;
    if let Some(lib) = &material_library {
        match materials {
            Ok(mats) => {
                let mat = match &material_name {
                    Some(name) => mats.iter().find(|m| &m.name == name),
                    None => mats.first(),
                };
                match mat {
                    Some(mat) => {
                        texture = mat.diffuse_texture.as_ref().map(|t| {
                            // `map_Kd -o 0 0 0 tex.png`: keep the file, not the options
                            if t.starts_with('-') {
                                t.split_ascii_whitespace().last().unwrap_or(t).to_string()
                            } else {
                                t.clone()
                            }
                        });
                    }
                    None => notes.push(format!(
                        "material '{}' is not in '{lib}'",
                        material_name.as_deref().unwrap_or("")
                    )),
                }
            }
            Err(e) => notes.push(format!(
                "material library '{lib}' could not be read ({}); no material or texture",
                side_note
                    .borrow_mut()
                    .take()
                    .unwrap_or_else(|| e.to_string())
            )),
        }
    }

    let (face_groups, group_names) = if s.has_groups {
        (Some(s.face_groups), s.group_names)
    } else {
        (None, Vec::new())
    };
    let mesh = TriMesh::from_parts(TriMeshParts {
        vertices,
        faces,
        uvs,
        uv_faces,
        face_groups,
        group_names,
        attributes,
        material_library,
        material_name,
        texture,
    })
    .map_err(|e| parse_err(path, 0, e.to_string()))?;
    Ok(ObjLoad { mesh, notes })
}

/// 1-based line number of the `row`-th (0-based) line starting with `keyword`.
fn nth_line(text: &str, keyword: &str, row: usize) -> usize {
    let mut k = 0;
    for (i, line) in text.lines().enumerate() {
        if first_word(line).0 == keyword {
            if k == row {
                return i + 1;
            }
            k += 1;
        }
    }
    0
}

/// Find where tobj's error is (tobj does not say) by re-checking the text.
fn locate(text: &str, path: &str, e: tobj::LoadError) -> Error {
    use tobj::LoadError as L;
    let (mut nv, mut nvt, mut nvn) = (0usize, 0usize, 0usize);
    let floats = |rest: &str| -> Vec<Option<f32>> {
        rest.split_ascii_whitespace()
            .map(|t| t.parse::<f32>().ok())
            .collect()
    };
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let (w, rest) = first_word(line);
        match w {
            "v" => {
                nv += 1;
                let f = floats(rest);
                let ok = matches!(f.len(), 3 | 4 | 6) && f.iter().all(Option::is_some);
                if !ok {
                    return parse_err(
                        path,
                        ln,
                        format!(
                            "vertex must be 'v x y z' (optionally w or r g b); got '{}'",
                            line.trim()
                        ),
                    );
                }
                if f.len() == 4 && f[3] == Some(0.0) {
                    return parse_err(path, ln, "vertex weight w is 0");
                }
            }
            "vt" => {
                nvt += 1;
                let f = floats(rest);
                if f.len() < 2 || f[..2].iter().any(Option::is_none) {
                    return parse_err(
                        path,
                        ln,
                        format!("texture coordinate must be 'vt u v'; got '{}'", line.trim()),
                    );
                }
            }
            "vn" => {
                nvn += 1;
                let f = floats(rest);
                if f.len() < 3 || f[..3].iter().any(Option::is_none) {
                    return parse_err(
                        path,
                        ln,
                        format!("normal must be 'vn x y z'; got '{}'", line.trim()),
                    );
                }
            }
            "f" => {
                for tok in rest.split_ascii_whitespace() {
                    let parts: Vec<&str> = tok.split('/').collect();
                    if parts.len() > 3 {
                        return parse_err(path, ln, format!("bad face corner '{tok}' (v/vt/vn)"));
                    }
                    let counts = [
                        (nv, "vertex", "vertices"),
                        (nvt, "texture coordinate", "texture coordinates"),
                        (nvn, "normal", "normals"),
                    ];
                    for (j, p) in parts.iter().enumerate() {
                        if p.is_empty() {
                            if j == 0 {
                                return parse_err(
                                    path,
                                    ln,
                                    format!("face corner '{tok}' has no vertex index"),
                                );
                            }
                            continue;
                        }
                        let Ok(x) = p.parse::<i64>() else {
                            return parse_err(
                                path,
                                ln,
                                format!("face corner '{tok}': '{p}' is not an integer index"),
                            );
                        };
                        let (n, what, plural) = counts[j];
                        let idx = if x < 0 { n as i64 + x } else { x - 1 };
                        if x == 0 {
                            return parse_err(path, ln, format!("face corner '{tok}': index 0 is invalid (OBJ indices start at 1; negative ones count back)"));
                        }
                        if idx < 0 || idx as usize >= n {
                            return parse_err(
                                path,
                                ln,
                                format!("face corner '{tok}' refers to {what} {x}, but only {n} {plural} are defined before this line"),
                            );
                        }
                    }
                }
            }
            _ => {}
        }
    }
    let hint = match e {
        L::FaceVertexOutOfBounds | L::FaceTexCoordOutOfBounds | L::FaceNormalOutOfBounds => {
            "a face index is out of range"
        }
        _ => "",
    };
    parse_err(
        path,
        0,
        format!("{e}{}{hint}", if hint.is_empty() { "" } else { ": " }),
    )
}

/// Write `mesh` as OBJ text: `mtllib`, `v` (with `r g b` when the mesh has a 3- or
/// 4-column u8 "color" attribute), `vt`, `vn` (the "normal" attribute), `usemtl`,
/// `g` and `f v/vt/vn`. Floats use the shortest text that reads back to the same
/// f32, so a save → load round trip is exact. `mtl_name` (a file name beside the
/// OBJ) is referenced, and the MTL text returned, when the mesh has a material or a
/// texture; `texture` overrides the mesh's texture reference in the MTL.
/// Returns `(obj_text, mtl_text)`.
///
/// Names are written on one line each (`g NAME`, `usemtl NAME`, `mtllib`, `map_Kd`):
/// OBJ has no escapes, so a line break or other control character in a name would
/// start a new statement (`"g1\nv 5 5 5"` adds a vertex, `"g1\nmtllib /dev/zero"`
/// a library). Such characters are written as `_`, see [`obj_safe_name`].
pub fn obj_dumps(
    mesh: &TriMesh,
    mtl_name: Option<&str>,
    texture: Option<&str>,
) -> (String, Option<String>) {
    let p = mesh.parts();
    let texture = texture.or(p.texture.as_deref()).map(obj_safe_name);
    let texture = texture.as_deref();
    let mtl_name = mtl_name.map(obj_safe_name);
    let mtl_name = mtl_name.as_deref();
    let group_names: Vec<String> = p.group_names.iter().map(|g| obj_safe_name(g)).collect();
    let mut o = String::with_capacity(p.vertices.len() * 40 + p.faces.len() * 30 + 256);
    o.push_str("# written by layeranim\n");
    let material = p
        .material_name
        .as_deref()
        .map(obj_safe_name)
        .or_else(|| texture.map(|_| "material_0".to_string()));
    let mtl = match (mtl_name, &material) {
        (Some(lib), Some(name)) => {
            let _ = writeln!(o, "mtllib {lib}");
            let mut m = String::new();
            let _ = writeln!(m, "# written by layeranim\nnewmtl {name}");
            m.push_str("Ka 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n");
            if let Some(t) = texture {
                let _ = writeln!(m, "map_Kd {t}");
            }
            Some(m)
        }
        _ => None,
    };
    let color = match p.attributes.get("color") {
        Some(Attribute::U8 { cols, data }) if *cols == 3 || *cols == 4 => Some((*cols, data)),
        _ => None,
    };
    for (i, v) in p.vertices.iter().enumerate() {
        let _ = write!(o, "v {} {} {}", v[0], v[1], v[2]);
        if let Some((cols, data)) = color {
            let c = &data[i * cols..i * cols + 3];
            let _ = write!(
                o,
                " {} {} {}",
                c[0] as f32 / 255.0,
                c[1] as f32 / 255.0,
                c[2] as f32 / 255.0
            );
        }
        o.push('\n');
    }
    let uv = match (&p.uvs, &p.uv_faces) {
        (Some(u), Some(f)) => Some((u, f)),
        _ => None,
    };
    if let Some((uvs, _)) = uv {
        for t in uvs.iter() {
            let _ = writeln!(o, "vt {} {}", t[0], t[1]);
        }
    }
    let normals = match p.attributes.get("normal") {
        Some(Attribute::F32 { cols: 3, data }) => Some(data),
        _ => None,
    };
    if let Some(n) = normals {
        for c in n.chunks_exact(3) {
            let _ = writeln!(o, "vn {} {} {}", c[0], c[1], c[2]);
        }
    }
    if let Some(name) = &material {
        if mtl.is_some() {
            let _ = writeln!(o, "usemtl {name}");
        }
    }
    let groups = p
        .face_groups
        .as_deref()
        .filter(|_| !p.group_names.is_empty());
    if let Some(fg) = groups {
        // Name every group up front unless first use already gives their order.
        let mut seen = vec![false; p.group_names.len()];
        let mut order = Vec::new();
        for &g in fg {
            if !seen[g as usize] {
                seen[g as usize] = true;
                order.push(g as usize);
            }
        }
        if order != (0..p.group_names.len()).collect::<Vec<_>>() {
            for name in &group_names {
                let _ = writeln!(o, "g {name}");
            }
        }
    } else if !group_names.is_empty() {
        for name in &group_names {
            let _ = writeln!(o, "g {name}");
        }
    }
    let mut last_group = u32::MAX;
    for (i, f) in p.faces.iter().enumerate() {
        if let Some(fg) = groups {
            if fg[i] != last_group {
                last_group = fg[i];
                let _ = writeln!(o, "g {}", group_names[last_group as usize]);
            }
        }
        o.push('f');
        for k in 0..3 {
            let v = f[k] + 1;
            match (uv, normals) {
                (Some((_, uf)), Some(_)) => {
                    let _ = write!(o, " {v}/{}/{v}", uf[i][k] + 1);
                }
                (Some((_, uf)), None) => {
                    let _ = write!(o, " {v}/{}", uf[i][k] + 1);
                }
                (None, Some(_)) => {
                    let _ = write!(o, " {v}//{v}");
                }
                (None, None) => {
                    let _ = write!(o, " {v}");
                }
            }
        }
        o.push('\n');
    }
    (o, mtl)
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUAD: &str = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 5 5 5\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl skin\ng a\nf 1/1 2/2 3/3 4/4\ng b\nf 1/1 3/3 2/2\n";

    #[test]
    fn keeps_file_order_groups_and_uvs() {
        let l = parse_obj(QUAD, "q.obj", None).unwrap();
        let m = &l.mesh;
        // vertex 5 is used by no face but is kept, in place
        assert_eq!(m.n_vertices(), 5);
        assert_eq!(m.vertices()[4], [5.0, 5.0, 5.0]);
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [0, 2, 1]]);
        assert_eq!(m.uv_faces().unwrap(), &[[0, 1, 2], [0, 2, 3], [0, 2, 1]]);
        assert_eq!(m.uvs().unwrap().len(), 4);
        assert_eq!(m.face_groups().unwrap(), &[0, 0, 1]);
        assert_eq!(m.group_names(), &["a".to_string(), "b".to_string()]);
        assert_eq!(m.material_library(), Some("m.mtl"));
        assert_eq!(m.material_name(), Some("skin"));
        // the library is missing: reported, not fatal
        assert!(l.notes.iter().any(|n| n.contains("m.mtl")), "{:?}", l.notes);
    }

    #[test]
    fn round_trip_is_exact() {
        let mut p = parse_obj(QUAD, "q.obj", None).unwrap().mesh.into_parts();
        p.vertices[1] = [0.1, 1.0e-7, -3.4028235e38];
        p.uvs.as_mut().unwrap()[2] = [0.333_333_34, 0.7];
        p.texture = Some("tex.png".into());
        p.attributes.insert(
            "normal".into(),
            Attribute::F32 {
                cols: 3,
                data: (0..15).map(|i| i as f32 / 7.0).collect(),
            },
        );
        p.attributes.insert(
            "color".into(),
            Attribute::U8 {
                cols: 3,
                data: (0..15).map(|i| (i * 17) as u8).collect(),
            },
        );
        let m = TriMesh::from_parts(p).unwrap();
        let dir = std::env::temp_dir().join(format!("layeranim-obj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (obj, mtl) = obj_dumps(&m, Some("m.mtl"), None);
        std::fs::write(dir.join("m.mtl"), mtl.unwrap()).unwrap();
        std::fs::write(dir.join("x.obj"), &obj).unwrap();
        let back = load_obj(&dir.join("x.obj")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(back.notes.is_empty(), "{:?}", back.notes);
        assert_eq!(back.mesh, m);
    }

    #[test]
    fn names_with_line_breaks_cannot_add_statements() {
        let mut p = TriMesh::new(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        )
        .unwrap()
        .parts()
        .clone();
        p.face_groups = Some(vec![0]);
        p.group_names = vec!["g1\nv 5 5 5".into()];
        p.material_name = Some("m\nmtllib /dev/zero".into());
        let m = TriMesh::from_parts(p).unwrap();
        let (obj, mtl) = obj_dumps(&m, Some("x.mtl"), Some("t.png\nmap_Kd /etc/passwd"));
        assert!(!obj.contains("\nv 5 5 5"), "{obj}");
        assert!(!obj.contains("\nmtllib /dev/zero"), "{obj}");
        assert!(!mtl.unwrap().contains("\nmap_Kd /etc/passwd"));
        let back = parse_obj(&obj, "x.obj", None).unwrap().mesh;
        assert_eq!(back.n_vertices(), 3);
        assert_eq!(back.parts().group_names, vec!["g1_v 5 5 5".to_string()]);
    }

    #[test]
    fn material_libraries_are_capped_confined_and_regular() {
        let dir = std::env::temp_dir().join(format!("layeranim-mtl-{}", std::process::id()));
        let sub = dir.join("asset");
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(dir.join("outside.mtl"), "newmtl a\nmap_Kd secret.png\n").unwrap();
        std::fs::write(sub.join("ok.mtl"), "newmtl a\nmap_Kd t.png\n").unwrap();
        let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n";
        for lib in [
            "/dev/zero",
            "../outside.mtl",
            "/etc/passwd",
            ".",
            "missing.mtl",
        ] {
            let l = parse_obj(&format!("mtllib {lib}\n{tri}"), "x.obj", Some(&sub)).unwrap();
            assert_eq!(l.mesh.parts().texture, None, "{lib}");
            assert!(
                l.notes.iter().any(|n| n.contains("could not be read")),
                "{lib}: {:?}",
                l.notes
            );
        }
        #[cfg(unix)]
        {
            let _ = std::os::unix::fs::symlink(dir.join("outside.mtl"), sub.join("link.mtl"));
            let l = parse_obj(&format!("mtllib link.mtl\n{tri}"), "x.obj", Some(&sub)).unwrap();
            assert!(
                l.notes.iter().any(|n| n.contains("outside")),
                "{:?}",
                l.notes
            );
        }
        let l = parse_obj(&format!("mtllib ok.mtl\n{tri}"), "x.obj", Some(&sub)).unwrap();
        assert_eq!(l.mesh.parts().texture.as_deref(), Some("t.png"));
        let big = vec![b'#'; (MAX_MTL_BYTES + 1) as usize];
        std::fs::write(sub.join("big.mtl"), big).unwrap();
        assert!(read_side_file(&sub, Path::new("big.mtl"), MAX_MTL_BYTES).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_index_names_the_line() {
        let e = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", "bad.obj", None).unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("bad.obj:5:"), "{s}");
        assert!(s.contains("refers to vertex 4"), "{s}");
        let e = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "z.obj", None).unwrap_err();
        assert!(e.to_string().contains("z.obj:4:"), "{e}");
    }

    #[test]
    fn bad_numbers_and_empty_files_are_errors() {
        let e = parse_obj("v 0 0 0\nv 1 x 0\n", "n.obj", None).unwrap_err();
        assert!(e.to_string().starts_with("n.obj:2:"), "{e}");
        let e = parse_obj("v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n", "nan.obj", None).unwrap_err();
        assert!(e.to_string().starts_with("nan.obj:2:"), "{e}");
        let e = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2", "t.obj", None).unwrap_err();
        assert!(e.to_string().starts_with("t.obj:4:"), "{e}");
        assert!(parse_obj("", "e.obj", None).is_err());
        assert!(parse_obj("# nothing\n", "e.obj", None).is_err());
    }

    #[test]
    fn per_face_normals_are_dropped_with_a_note() {
        let t = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nvn 0 0 1\nvn 0 0 -1\n\
                 f 1//1 2//1 3//1\nf 2//2 4//2 3//2\n";
        let l = parse_obj(t, "n.obj", None).unwrap();
        assert!(!l.mesh.attributes().contains_key("normal"));
        assert!(l.notes.iter().any(|n| n.contains("normals")));
        let t = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n";
        let l = parse_obj(t, "n.obj", None).unwrap();
        assert!(l.mesh.attributes().contains_key("normal"));
        assert!(l.mesh.face_groups().is_none());
    }

    #[test]
    fn polygons_are_fans_and_relative_indices_work() {
        let t = "v 0 0 0\nv 1 0 0\nv 2 1 0\nv 1 2 0\nv 0 1 0\nf -5 -4 -3 -2 -1\n";
        let m = parse_obj(t, "p.obj", None).unwrap().mesh;
        assert_eq!(m.faces(), &[[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    }
}
