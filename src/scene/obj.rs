//! Scene loading: Wavefront OBJ geometry with MTL materials and their textures.
//!
//! The parser works on bytes and never panics on malformed input. What it does with each kind
//! of trouble:
//!
//! | input | result |
//! |---|---|
//! | unreadable file, non-numeric or missing `v`/`vt`/`vn` components | [`Error::Parse`] with the line |
//! | UTF-16 with a byte-order mark | decoded, then parsed |
//! | NUL bytes without a UTF-16 BOM (binary data) | [`Error::Parse`] |
//! | face index 0 or out of range, face with < 3 corners | face skipped, warning |
//! | `p`/`l` elements, unknown keywords | ignored (counted in a warning) |
//! | NaN/Inf coordinates | kept; the triangles using them are dropped when drawn |
//! | missing MTL file, unknown `usemtl` name | default material, warning |
//! | missing or undecodable texture | the material keeps its `Kd` without the map, warning |
//! | malformed MTL value | that field keeps its default, warning |
//!
//! Faces are fan-triangulated (`0, i, i+1`). A face whose corners all carry a normal index is
//! smooth (vertices de-duplicated on their `v/vt/vn` triple); any other face gets its flat normal
//! `normalize(cross(b - a, c - a))`, as `SCENE_SPEC.md` prescribes.
//!
//! (A loader of its own rather than `tobj`: that panics on some hostile input, e.g. a `vt`
//! index of 0 with texture coordinates present, or `Kd 1 2` in an MTL, and cannot tell a
//! corner without a normal index from one with. `tobj` is a dev-dependency that the tests
//! compare this loader against on well-formed files.)

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};

use crate::error::{Error, Result};
use crate::io::{load_texture, read_regular_file};
use crate::limits;
use crate::scene::{Bounds, Lights, Material, Scene, SceneBuilder, TextureId};

/// What to load besides geometry.
#[derive(Clone, Debug)]
pub struct LoadOptions {
    /// Read `mtllib`/`usemtl` and the materials' textures. When false, every triangle gets the
    /// default material (albedo 0.8), as the peer benchmark scene prescribes.
    pub materials: bool,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions { materials: true }
    }
}

impl LoadOptions {
    /// The options of `SCENE_SPEC.md`: geometry only.
    pub fn scene_spec() -> LoadOptions {
        LoadOptions { materials: false }
    }
}

/// A loaded scene with what the loader had to work around.
#[derive(Debug)]
pub struct Loaded {
    /// The scene, lit with [`Lights::scene_spec`] until the caller sets other lights.
    pub scene: Scene,
    /// One line per kind of problem that was worked around.
    pub warnings: Vec<String>,
}

/// Loads an OBJ file (and, with [`LoadOptions::materials`], its MTL files and textures).
///
/// What the loader works around (a missing MTL or texture file, an unreadable texture, faces
/// with bad indices) is listed in [`Loaded::warnings`], and the scene is drawn without it: a
/// material whose texture cannot be read keeps its colours. A crate built without the `png`
/// feature reads no texture file, so every texture becomes such a warning.
///
/// ```no_run
/// let loaded = tegula::load_obj("model.obj", &tegula::LoadOptions::default())?;
/// for w in &loaded.warnings {
///     eprintln!("model.obj: {w}");
/// }
/// # Ok::<(), tegula::Error>(())
/// ```
pub fn load_obj(path: impl AsRef<Path>, opts: &LoadOptions) -> Result<Loaded> {
    let path = path.as_ref();
    let bytes = read_regular_file(path, limits::MAX_OBJ_BYTES).map_err(|e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    parse_obj(&bytes, path, &base, opts)
}

/// Parses OBJ bytes; `name` is used in messages and `base` resolves `mtllib` paths.
pub fn parse_obj(bytes: &[u8], name: &Path, base: &Path, opts: &LoadOptions) -> Result<Loaded> {
    let text = decode_text(bytes, name)?;
    let mut p = ObjParser::new(name, base, opts);
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        p.line(i + 1, line)?;
    }
    p.finish()
}

/// Turns UTF-16 (with BOM) into UTF-8, strips a UTF-8 BOM, rejects other binary data.
pub(crate) fn decode_text<'a>(bytes: &'a [u8], name: &Path) -> Result<std::borrow::Cow<'a, [u8]>> {
    let utf16 = |le: bool| -> Result<std::borrow::Cow<'a, [u8]>> {
        let units = bytes[2..].chunks_exact(2).map(|c| {
            if le {
                u16::from_le_bytes([c[0], c[1]])
            } else {
                u16::from_be_bytes([c[0], c[1]])
            }
        });
        let s: String = char::decode_utf16(units)
            .map(|r| r.unwrap_or(char::REPLACEMENT_CHARACTER))
            .collect();
        Ok(std::borrow::Cow::Owned(s.into_bytes()))
    };
    match bytes {
        [0xFF, 0xFE, ..] => utf16(true),
        [0xFE, 0xFF, ..] => utf16(false),
        [0xEF, 0xBB, 0xBF, rest @ ..] => check_binary(rest, name).map(std::borrow::Cow::Borrowed),
        _ => check_binary(bytes, name).map(std::borrow::Cow::Borrowed),
    }
}

pub(crate) fn check_binary<'a>(b: &'a [u8], name: &Path) -> Result<&'a [u8]> {
    if let Some(pos) = b.iter().position(|&c| c == 0) {
        let line = b[..pos].iter().filter(|&&c| c == b'\n').count() + 1;
        return Err(Error::Parse {
            path: name.to_path_buf(),
            line,
            message:
                "NUL byte: binary data or UTF-16 without a byte-order mark, not an OBJ/MTL text"
                    .into(),
        });
    }
    Ok(b)
}

/// Splits a line into whitespace-separated tokens after stripping a `#` comment.
pub(crate) fn tokens(line: &[u8]) -> impl Iterator<Item = &[u8]> {
    let end = line.iter().position(|&c| c == b'#').unwrap_or(line.len());
    line[..end]
        .split(|c| c.is_ascii_whitespace())
        .filter(|t| !t.is_empty())
}

pub(crate) fn parse_f32(t: &[u8]) -> Option<f32> {
    std::str::from_utf8(t).ok()?.parse::<f32>().ok()
}

/// Counts occurrences of one kind of problem and keeps the first line it happened on.
#[derive(Default)]
pub(crate) struct Warnings {
    kinds: Vec<(String, usize, usize)>,
}

impl Warnings {
    fn add(&mut self, kind: &str, line: usize) {
        if let Some(k) = self.kinds.iter_mut().find(|k| k.0 == kind) {
            k.1 += 1;
        } else {
            self.kinds.push((kind.to_string(), 1, line));
        }
    }
    fn lines(self, file: &Path) -> Vec<String> {
        self.kinds
            .into_iter()
            .map(|(k, n, l)| {
                if l > 0 {
                    format!("{}: {k} ({n}x, first at line {l})", file.display())
                } else {
                    format!("{}: {k}", file.display())
                }
            })
            .collect()
    }
}

/// One MTL material before its textures are loaded.
#[derive(Clone, Debug)]
pub(crate) struct MtlRecord {
    mat: Material,
    diffuse_map: Option<PathBuf>,
    alpha_map: Option<PathBuf>,
    has_d: bool,
}

pub(crate) const NONE: u32 = u32::MAX;

pub(crate) struct ObjParser<'a> {
    name: &'a Path,
    base: &'a Path,
    opts: &'a LoadOptions,
    positions: Vec<Vec3>,
    texcoords: Vec<Vec2>,
    normals: Vec<Vec3>,
    builder: SceneBuilder,
    /// Per OBJ position: first builder vertex made from it; chains through `next`.
    first: Vec<u32>,
    next: Vec<u32>,
    key: Vec<(u32, u32)>,
    mtl: Vec<MtlRecord>,
    mtl_index: HashMap<Vec<u8>, usize>,
    /// MTL record index -> scene material index, made on first use.
    used: HashMap<usize, u32>,
    current: Option<usize>,
    current_scene_mat: u32,
    default_mat: Option<u32>,
    warnings: Warnings,
    corners: Vec<(u32, u32, u32)>,
}

impl<'a> ObjParser<'a> {
    fn new(name: &'a Path, base: &'a Path, opts: &'a LoadOptions) -> ObjParser<'a> {
        ObjParser {
            name,
            base,
            opts,
            positions: Vec::new(),
            texcoords: Vec::new(),
            normals: Vec::new(),
            builder: SceneBuilder::new(),
            first: Vec::new(),
            next: Vec::new(),
            key: Vec::new(),
            mtl: Vec::new(),
            mtl_index: HashMap::new(),
            used: HashMap::new(),
            current: None,
            current_scene_mat: NONE,
            default_mat: None,
            warnings: Warnings::default(),
            corners: Vec::new(),
        }
    }

    fn err(&self, line: usize, message: impl Into<String>) -> Error {
        Error::Parse {
            path: self.name.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    fn floats<const N: usize>(
        &self,
        ln: usize,
        kw: &str,
        rest: &mut dyn Iterator<Item = &[u8]>,
        need: usize,
    ) -> Result<[f32; N]> {
        let mut out = [0.0f32; N];
        for (i, o) in out.iter_mut().enumerate() {
            match rest.next() {
                Some(t) => {
                    *o = parse_f32(t).ok_or_else(|| {
                        self.err(
                            ln,
                            format!("`{kw}`: `{}` is not a number", String::from_utf8_lossy(t)),
                        )
                    })?
                }
                None if i >= need => break,
                None => return Err(self.err(ln, format!("`{kw}` needs {need} numbers, got {i}"))),
            }
        }
        Ok(out)
    }

    fn line(&mut self, ln: usize, line: &[u8]) -> Result<()> {
        let mut it = tokens(line);
        let Some(kw) = it.next() else { return Ok(()) };
        match kw {
            b"v" => {
                let [x, y, z] = self.floats::<3>(ln, "v", &mut it, 3)?;
                if self.positions.len() >= limits::MAX_VERTICES {
                    return Err(Error::Capacity(format!(
                        "more than {} vertices",
                        limits::MAX_VERTICES
                    )));
                }
                self.positions.push(Vec3::new(x, y, z));
                self.first.push(NONE);
            }
            b"vt" => {
                let [u, v] = self.floats::<2>(ln, "vt", &mut it, 1)?;
                self.texcoords.push(Vec2::new(u, v));
            }
            b"vn" => {
                let [x, y, z] = self.floats::<3>(ln, "vn", &mut it, 3)?;
                self.normals.push(Vec3::new(x, y, z));
            }
            b"f" => self.face(ln, it),
            b"usemtl" if self.opts.materials => {
                let name = rest_of_line(line, kw.len());
                match self.mtl_index.get(name.as_slice()) {
                    Some(&i) => {
                        self.current = Some(i);
                        self.current_scene_mat = NONE;
                    }
                    None => {
                        self.warnings.add(
                            &format!(
                                "unknown material `{}`: default material used",
                                String::from_utf8_lossy(&name)
                            ),
                            ln,
                        );
                        self.current = None;
                        self.current_scene_mat = NONE;
                    }
                }
            }
            b"mtllib" if self.opts.materials => {
                let files: Vec<Vec<u8>> = it.map(<[u8]>::to_vec).collect();
                for f in files {
                    self.load_mtllib(ln, &f);
                }
            }
            b"usemtl" | b"mtllib" | b"o" | b"g" | b"s" | b"vp" | b"cstype" | b"deg" | b"end" => {}
            b"l" | b"p" => self.warnings.add("point/line elements ignored", ln),
            _ => self.warnings.add(
                &format!("unknown keyword `{}` ignored", String::from_utf8_lossy(kw)),
                ln,
            ),
        }
        Ok(())
    }

    fn resolve(idx: &[u8], count: usize) -> Option<u32> {
        let i: i64 = std::str::from_utf8(idx).ok()?.parse().ok()?;
        let r = if i > 0 {
            i - 1
        } else if i < 0 {
            count as i64 + i
        } else {
            return None;
        };
        (r >= 0 && (r as usize) < count).then_some(r as u32)
    }

    fn face<'l>(&mut self, ln: usize, it: impl Iterator<Item = &'l [u8]>) {
        self.corners.clear();
        for c in it {
            let mut parts = c.split(|&b| b == b'/');
            let v = parts
                .next()
                .and_then(|p| Self::resolve(p, self.positions.len()));
            let vt = match parts.next() {
                None | Some(b"") => Some(NONE),
                Some(p) => Self::resolve(p, self.texcoords.len()),
            };
            let vn = match parts.next() {
                None | Some(b"") => Some(NONE),
                Some(p) => Self::resolve(p, self.normals.len()),
            };
            match (v, vt, vn, parts.next()) {
                (Some(v), Some(vt), Some(vn), None) => self.corners.push((v, vt, vn)),
                _ => {
                    self.warnings.add(
                        "face with an index that is 0, out of range or not a number skipped",
                        ln,
                    );
                    return;
                }
            }
        }
        if self.corners.len() < 3 {
            self.warnings
                .add("face with fewer than 3 corners skipped", ln);
            return;
        }
        let mat = self.scene_material();
        let textured = self
            .current
            .is_some_and(|m| self.mtl[m].diffuse_map.is_some() || self.mtl[m].alpha_map.is_some());
        let smooth = self.corners.iter().all(|c| c.2 != NONE);
        let corners = std::mem::take(&mut self.corners);
        let verts: Vec<u32> = corners
            .iter()
            .map(|&(v, vt, vn)| {
                let vt = if textured { vt } else { NONE };
                let vn = if smooth { vn } else { NONE };
                self.vertex(v, vt, vn)
            })
            .collect();
        for i in 1..verts.len() - 1 {
            self.builder
                .triangle([verts[0], verts[i], verts[i + 1]], mat);
        }
        self.corners = corners;
    }

    /// The builder vertex for an OBJ corner, made once per distinct `(v, vt, vn)`.
    fn vertex(&mut self, v: u32, vt: u32, vn: u32) -> u32 {
        let mut cur = self.first[v as usize];
        while cur != NONE {
            if self.key[cur as usize] == (vt, vn) {
                return cur;
            }
            cur = self.next[cur as usize];
        }
        let n = (vn != NONE).then(|| self.normals[vn as usize]);
        let uv = (vt != NONE).then(|| self.texcoords[vt as usize]);
        let id = self.builder.vertex(self.positions[v as usize], n, uv);
        self.key.push((vt, vn));
        self.next.push(self.first[v as usize]);
        self.first[v as usize] = id;
        id
    }

    fn scene_material(&mut self) -> u32 {
        if self.current_scene_mat != NONE {
            return self.current_scene_mat;
        }
        let m = match self.current {
            Some(i) => {
                if let Some(&m) = self.used.get(&i) {
                    m
                } else {
                    let m = self.builder.material(self.mtl[i].mat.clone());
                    self.used.insert(i, m);
                    m
                }
            }
            None => *self
                .default_mat
                .get_or_insert_with(|| self.builder.material(Material::default())),
        };
        self.current_scene_mat = m;
        m
    }

    fn load_mtllib(&mut self, ln: usize, file: &[u8]) {
        let path = self.base.join(native_path(file));
        match read_regular_file(&path, limits::MAX_MTL_BYTES) {
            Ok(bytes) => match decode_text(&bytes, &path) {
                Ok(text) => {
                    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
                    for rec in parse_mtl(&text, &dir, &path, &mut self.warnings) {
                        let key = rec.mat.name.as_bytes().to_vec();
                        self.mtl_index.entry(key).or_insert(self.mtl.len());
                        self.mtl.push(rec);
                    }
                }
                Err(e) => self
                    .warnings
                    .add(&format!("{e}: its materials are missing"), ln),
            },
            Err(e) => self.warnings.add(
                &format!(
                    "material library {} unreadable ({e}): default material used",
                    path.display()
                ),
                ln,
            ),
        }
    }

    fn finish(mut self) -> Result<Loaded> {
        // Textures for the materials that are actually used, each file loaded once.
        let mut tex_ids: HashMap<PathBuf, Option<TextureId>> = HashMap::new();
        let mut fixes: Vec<(u32, Option<TextureId>, Option<TextureId>)> = Vec::new();
        let mut used: Vec<(usize, u32)> = self.used.iter().map(|(&a, &b)| (a, b)).collect();
        used.sort_unstable_by_key(|u| u.1);
        for (rec, scene_mat) in used {
            let r = self.mtl[rec].clone();
            let mut load = |p: &Option<PathBuf>,
                            w: &mut Warnings,
                            b: &mut SceneBuilder|
             -> Option<TextureId> {
                let p = p.as_ref()?;
                *tex_ids
                    .entry(p.clone())
                    .or_insert_with(|| match load_texture(p) {
                        Ok(t) => Some(b.texture(t)),
                        Err(e) => {
                            w.add(
                                &format!("{e}: material `{}` drawn without it", r.mat.name),
                                0,
                            );
                            None
                        }
                    })
            };
            let d = load(&r.diffuse_map, &mut self.warnings, &mut self.builder);
            let a = load(&r.alpha_map, &mut self.warnings, &mut self.builder);
            fixes.push((scene_mat, d, a));
        }
        let mut builder = self.builder;
        builder.include_in_bounds(Bounds::of_points(&self.positions));
        if builder.triangle_count() == 0 {
            self.warnings.add("no triangles: the scene is empty", 0);
        }
        let mut scene = builder.build(Lights::scene_spec())?;
        for (m, d, a) in fixes {
            let mat = &mut scene.materials[m as usize];
            mat.diffuse_map = d;
            mat.alpha_map = a;
        }
        let nonfinite = self.positions.iter().filter(|p| !p.is_finite()).count();
        if nonfinite > 0 {
            self.warnings.add(
                &format!(
                    "{nonfinite} positions are NaN or infinite: their triangles are not drawn"
                ),
                0,
            );
        }
        scene.validate()?;
        Ok(Loaded {
            scene,
            warnings: self.warnings.lines(self.name),
        })
    }
}

/// The bytes after the keyword, trimmed (names may contain spaces).
pub(crate) fn rest_of_line(line: &[u8], kw_len: usize) -> Vec<u8> {
    let end = line.iter().position(|&c| c == b'#').unwrap_or(line.len());
    let start = line
        .iter()
        .position(|c| !c.is_ascii_whitespace())
        .unwrap_or(0)
        + kw_len;
    line.get(start..end.max(start))
        .unwrap_or(&[])
        .trim_ascii()
        .to_vec()
}

/// MTL files from Windows tools use `\` and `.\`; turn them into a native relative path.
pub(crate) fn native_path(p: &[u8]) -> PathBuf {
    let s = String::from_utf8_lossy(p).replace('\\', "/");
    let s = s.strip_prefix("./").unwrap_or(&s);
    PathBuf::from(s)
}

pub(crate) fn parse_mtl(text: &[u8], dir: &Path, path: &Path, w: &mut Warnings) -> Vec<MtlRecord> {
    let mut out: Vec<MtlRecord> = Vec::new();
    let bad = |w: &mut Warnings, ln: usize, kw: &[u8]| {
        w.add(
            &format!(
                "{}: malformed `{}` value ignored",
                path.display(),
                String::from_utf8_lossy(kw)
            ),
            ln,
        )
    };
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        let ln = i + 1;
        let mut it = tokens(line);
        let Some(kw) = it.next() else { continue };
        if kw == b"newmtl" {
            let name = String::from_utf8_lossy(&rest_of_line(line, kw.len())).into_owned();
            out.push(MtlRecord {
                mat: Material {
                    name,
                    ..Material::default()
                },
                diffuse_map: None,
                alpha_map: None,
                has_d: false,
            });
            continue;
        }
        let Some(rec) = out.last_mut() else { continue };
        let nums: Vec<Option<f32>> = it.map(parse_f32).collect();
        let color = |nums: &[Option<f32>]| -> Option<Vec3> {
            match nums {
                [Some(r)] => Some(Vec3::splat(*r)),
                [Some(r), Some(g), Some(b), ..] => Some(Vec3::new(*r, *g, *b)),
                _ => None,
            }
            .filter(|c| c.is_finite())
        };
        let scalar =
            |nums: &[Option<f32>]| nums.first().copied().flatten().filter(|v| v.is_finite());
        match kw {
            b"Kd" => match color(&nums) {
                Some(c) => rec.mat.diffuse = c,
                None => bad(w, ln, kw),
            },
            b"Ks" => match color(&nums) {
                Some(c) => rec.mat.specular = c,
                None => bad(w, ln, kw),
            },
            b"Ke" => match color(&nums) {
                Some(c) => rec.mat.emissive = c,
                None => bad(w, ln, kw),
            },
            b"Ns" => match scalar(&nums) {
                Some(v) => rec.mat.shininess = v.clamp(0.0, 10000.0),
                None => bad(w, ln, kw),
            },
            // `d` wins over `Tr` when a file gives both (they often disagree).
            b"d" => match scalar(&nums) {
                Some(v) => {
                    rec.mat.opacity = v.clamp(0.0, 1.0);
                    rec.has_d = true;
                }
                None => bad(w, ln, kw),
            },
            b"Tr" => match scalar(&nums) {
                Some(v) if !rec.has_d => rec.mat.opacity = (1.0 - v).clamp(0.0, 1.0),
                Some(_) => {}
                None => bad(w, ln, kw),
            },
            b"map_Kd" | b"map_d" => match map_file(line, kw.len()) {
                Some(f) => {
                    let p = dir.join(native_path(&f));
                    if kw == b"map_Kd" {
                        rec.diffuse_map = Some(p);
                    } else {
                        rec.alpha_map = Some(p);
                    }
                }
                None => bad(w, ln, kw),
            },
            _ => {}
        }
    }
    out
}

/// The file name of a `map_*` statement after its options (`-s 1 1 1`, `-bm 0.5`, ...).
pub(crate) fn map_file(line: &[u8], kw_len: usize) -> Option<Vec<u8>> {
    let rest = rest_of_line(line, kw_len);
    let toks: Vec<&[u8]> = tokens(&rest).collect();
    let mut i = 0;
    while i < toks.len() && toks[i].starts_with(b"-") && toks[i].len() > 1 {
        let args = match toks[i] {
            b"-o" | b"-s" | b"-t" => 3,
            b"-mm" => 2,
            _ => 1,
        };
        i += 1;
        let mut taken = 0;
        while taken < args && i < toks.len() && (parse_f32(toks[i]).is_some() || args == 1) {
            i += 1;
            taken += 1;
            if args == 1 {
                break;
            }
        }
    }
    (i < toks.len()).then(|| toks[i..].join(&b' '))
}
