//! The caller's input: geometry, materials, textures and lights.
//!
//! A [`Scene`] is one indexed triangle mesh in world space. Every channel that not every scene
//! has is optional, and the renderer derives its g-buffer layout from which ones are present:
//! no texture coordinates → no texcoord interpolation, no textures → no albedo channel, one
//! material → no material-id channel.

pub mod demo;
pub(crate) mod obj;
pub(crate) mod texture;

use glam::{Vec2, Vec3};

use crate::error::{invalid, Result};
use crate::limits;
use crate::scene::texture::Texture;

/// Index of a texture in [`Scene::textures`].
pub type TextureId = u32;

/// A surface description, following the MTL fields tegula understands.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// Name from the MTL file (or made up).
    pub name: String,
    /// Diffuse albedo `Kd`, linear.
    pub diffuse: Vec3,
    /// Diffuse texture `map_Kd`, multiplied with `diffuse`.
    pub diffuse_map: Option<TextureId>,
    /// Specular colour `Ks`, linear.
    pub specular: Vec3,
    /// Blinn-Phong exponent `Ns`.
    pub shininess: f32,
    /// Emitted radiance `Ke`, added after lighting.
    pub emissive: Vec3,
    /// Opacity from `d` (or `1 - Tr` when only `Tr` is given); 1 = opaque.
    pub opacity: f32,
    /// Alpha cut-out `map_d`: texels with alpha below 0.5 are discarded (alpha-tested, so the
    /// surface stays in the opaque pass).
    pub alpha_map: Option<TextureId>,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            diffuse: Vec3::splat(0.8),
            diffuse_map: None,
            specular: Vec3::ZERO,
            shininess: 1.0,
            emissive: Vec3::ZERO,
            opacity: 1.0,
            alpha_map: None,
        }
    }
}

impl Material {
    /// A material with this diffuse colour and defaults otherwise.
    pub fn diffuse(name: &str, diffuse: Vec3) -> Material {
        Material {
            name: name.into(),
            diffuse,
            ..Material::default()
        }
    }
}

/// A light at infinity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// Unit vector *towards* the light, world space.
    pub direction: Vec3,
    /// Linear colour times intensity.
    pub color: Vec3,
}

/// A point light with inverse-square fall-off.
///
/// Its contribution at distance `d` is `color * intensity / d² * (1 - (d/r)⁴)²` for `d < r` and
/// zero beyond the radius `r`: the window makes the cut at the radius smooth, so culling a light
/// outside its sphere never shows as a seam. `d²` is clamped below at `(r * 1e-3)²`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLight {
    /// World-space position.
    pub position: Vec3,
    /// Linear colour (each channel usually in [0, 1]).
    pub color: Vec3,
    /// Scale of `color`: radiant intensity in "colour units at distance 1".
    pub intensity: f32,
    /// Distance beyond which the light contributes nothing.
    pub radius: f32,
}

impl PointLight {
    /// The radius at which the unwindowed inverse-square term falls to `cutoff`
    /// (`sqrt(intensity * max(color) / cutoff)`).
    pub fn radius_for_cutoff(color: Vec3, intensity: f32, cutoff: f32) -> f32 {
        (intensity * color.max_element() / cutoff).sqrt()
    }
}

/// All lights of a scene. Shading is `emissive + albedo * (ambient + Σ diffuse) + Σ specular`.
#[derive(Clone, Debug, PartialEq)]
pub struct Lights {
    /// Constant ambient term, multiplied with the albedo.
    pub ambient: Vec3,
    /// Directional lights (usually zero or one).
    pub directional: Vec<DirectionalLight>,
    /// Point lights, culled per tile by their bounding sphere.
    pub points: Vec<PointLight>,
}

impl Default for Lights {
    fn default() -> Self {
        Lights::scene_spec()
    }
}

impl Lights {
    /// The lighting of `SCENE_SPEC.md`: ambient 0.15, one white directional light of 0.85
    /// from `normalize(0.4, 1.0, 0.6)`.
    pub fn scene_spec() -> Lights {
        Lights {
            ambient: Vec3::splat(0.15),
            directional: vec![DirectionalLight {
                direction: Vec3::new(0.4, 1.0, 0.6).normalize(),
                color: Vec3::splat(0.85),
            }],
            points: Vec::new(),
        }
    }
}

/// How normals are given.
#[derive(Clone, Debug, PartialEq)]
pub enum Normals {
    /// One normal per vertex, interpolated and re-normalized per pixel.
    PerVertex(Vec<Vec3>),
    /// One flat normal per triangle, not necessarily of unit length; no interpolation.
    /// [`SceneBuilder::build`] gives it to a mesh without normals (the faces' own) and to one
    /// whose every triangle has three equal vertex normals (those).
    PerTriangle(Vec<Vec3>),
}

/// Axis-aligned bounds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Bounds {
    /// Bounds of the finite points; `None` when there are none.
    pub fn of_points<'a>(points: impl IntoIterator<Item = &'a Vec3>) -> Option<Bounds> {
        let mut b: Option<Bounds> = None;
        for p in points {
            if !p.is_finite() {
                continue;
            }
            b = Some(match b {
                None => Bounds { min: *p, max: *p },
                Some(b) => Bounds {
                    min: b.min.min(*p),
                    max: b.max.max(*p),
                },
            });
        }
        b
    }
    /// Centre point.
    pub fn center(&self) -> Vec3 {
        (self.min + self.max) * 0.5
    }
    /// Half the diagonal.
    pub fn radius(&self) -> f32 {
        (self.max - self.min).length() * 0.5
    }
}

/// One indexed triangle mesh in world space, with its materials, textures and lights.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Normals, per vertex or per triangle.
    pub normals: Normals,
    /// Texture coordinates per vertex (OBJ convention: v = 0 at the image's bottom), if any.
    pub texcoords: Option<Vec<Vec2>>,
    /// Triangles as vertex indices, in submission order.
    pub triangles: Vec<[u32; 3]>,
    /// Material index per triangle; empty when every triangle uses material 0.
    pub triangle_materials: Vec<u32>,
    /// Materials; never empty.
    pub materials: Vec<Material>,
    /// Textures referenced by materials.
    pub textures: Vec<Texture>,
    /// Lights.
    pub lights: Lights,
    /// Bounds used for auto-framing: by convention those of every position the file declared,
    /// referenced or not (as `SCENE_SPEC.md` prescribes).
    pub bounds: Option<Bounds>,
}

impl Scene {
    /// An empty scene with the default material and the spec lighting.
    pub fn new() -> Scene {
        Scene {
            positions: Vec::new(),
            normals: Normals::PerTriangle(Vec::new()),
            texcoords: None,
            triangles: Vec::new(),
            triangle_materials: Vec::new(),
            materials: vec![Material::default()],
            textures: Vec::new(),
            lights: Lights::scene_spec(),
            bounds: None,
        }
    }

    /// Builds a scene from positions and triangles with flat normals and one material.
    pub fn from_triangles(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Scene> {
        let normals = Normals::PerTriangle(face_normals(&positions, &triangles));
        let bounds = Bounds::of_points(&positions);
        let s = Scene {
            positions,
            normals,
            triangles,
            bounds,
            ..Scene::new()
        };
        s.validate()?;
        Ok(s)
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Material index of triangle `t`.
    #[inline]
    pub fn material_of(&self, t: usize) -> u32 {
        if self.triangle_materials.is_empty() {
            0
        } else {
            self.triangle_materials[t]
        }
    }

    /// Recomputes [`Scene::bounds`] from the positions.
    pub fn update_bounds(&mut self) {
        self.bounds = Bounds::of_points(&self.positions);
    }

    /// Checks every index and array length, so the pipeline can index without bounds worries.
    ///
    /// Non-finite positions are allowed (their triangles are dropped when drawn).
    pub fn validate(&self) -> Result<()> {
        let nv = self.positions.len();
        if nv > limits::MAX_VERTICES {
            return Err(crate::Error::Capacity(format!("{nv} vertices")));
        }
        if self.triangles.len() > limits::MAX_TRIANGLES {
            return Err(crate::Error::Capacity(format!(
                "{} triangles exceed {}",
                self.triangles.len(),
                limits::MAX_TRIANGLES
            )));
        }
        if let Some((i, t)) = self
            .triangles
            .iter()
            .enumerate()
            .find(|(_, t)| t.iter().any(|&v| v as usize >= nv))
        {
            return Err(invalid!("triangle {i} {t:?} indexes past {nv} vertices"));
        }
        match &self.normals {
            Normals::PerVertex(n) if n.len() != nv => {
                return Err(invalid!("{} normals for {nv} vertices", n.len()))
            }
            Normals::PerTriangle(n) if n.len() != self.triangles.len() => {
                return Err(invalid!(
                    "{} face normals for {} triangles",
                    n.len(),
                    self.triangles.len()
                ))
            }
            _ => {}
        }
        if let Some(tc) = &self.texcoords {
            if tc.len() != nv {
                return Err(invalid!("{} texcoords for {nv} vertices", tc.len()));
            }
        }
        if self.materials.is_empty() {
            return Err(invalid!("a scene needs at least one material"));
        }
        if !self.triangle_materials.is_empty() {
            if self.triangle_materials.len() != self.triangles.len() {
                return Err(invalid!(
                    "{} material ids for {} triangles",
                    self.triangle_materials.len(),
                    self.triangles.len()
                ));
            }
            if let Some(m) = self
                .triangle_materials
                .iter()
                .find(|&&m| m as usize >= self.materials.len())
            {
                return Err(invalid!("material id {m} past {}", self.materials.len()));
            }
        }
        for m in &self.materials {
            for t in [m.diffuse_map, m.alpha_map].into_iter().flatten() {
                if t as usize >= self.textures.len() {
                    return Err(invalid!("material {} uses missing texture {t}", m.name));
                }
            }
        }
        if self.lights.points.len() > limits::MAX_POINT_LIGHTS {
            return Err(crate::Error::Capacity(format!(
                "{} point lights exceed {}",
                self.lights.points.len(),
                limits::MAX_POINT_LIGHTS
            )));
        }
        Ok(())
    }
}

impl Default for Scene {
    fn default() -> Self {
        Scene::new()
    }
}

/// Flat normals `normalize(cross(b - a, c - a))` per triangle; zero for degenerate ones and for
/// ones with an index out of range (which [`Scene::validate`] rejects, and the renderer drops).
pub fn face_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    triangles
        .iter()
        .map(|t| {
            let p = |k: usize| positions.get(t[k] as usize).copied();
            match (p(0), p(1), p(2)) {
                (Some(a), Some(b), Some(c)) => (b - a).cross(c - a).normalize_or_zero(),
                _ => Vec3::ZERO,
            }
        })
        .collect()
}

/// Collects vertices and triangles with optional per-vertex normals and texture coordinates and
/// turns them into a [`Scene`], deciding the normal layout the way `SCENE_SPEC.md` does: a
/// triangle whose three vertices all have a normal is smooth; any other gets its flat face normal.
/// If no triangle is smooth, normals are stored per triangle (no per-vertex channel at all).
///
/// ```
/// use tegula::glam::{Vec2, Vec3};
/// use tegula::{Lights, Material, PointLight, SceneBuilder};
///
/// // A red unit quad facing +z, lit by the SCENE_SPEC light and one point light.
/// let mut b = SceneBuilder::new();
/// let red = b.material(Material::diffuse("red", Vec3::new(0.8, 0.1, 0.1)));
/// let n = Some(Vec3::Z);
/// let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
/// let v: Vec<u32> = corners
///     .iter()
///     .map(|&(x, y)| b.vertex(Vec3::new(x, y, 0.0), n, Some(Vec2::new(x, y) * 0.5 + 0.5)))
///     .collect();
/// b.triangle([v[0], v[1], v[2]], red);
/// b.triangle([v[0], v[2], v[3]], red);
/// let mut lights = Lights::scene_spec();
/// lights.points.push(PointLight {
///     position: Vec3::new(0.0, 0.0, 1.0),
///     color: Vec3::ONE,
///     intensity: 1.0,
///     radius: 3.0,
/// });
/// let scene = b.build(lights)?;
/// assert_eq!(scene.triangle_count(), 2);
/// # Ok::<(), tegula::Error>(())
/// ```
#[derive(Clone, Debug, Default)]
pub struct SceneBuilder {
    positions: Vec<Vec3>,
    normals: Vec<Option<Vec3>>,
    texcoords: Vec<Option<Vec2>>,
    any_texcoord: bool,
    triangles: Vec<[u32; 3]>,
    materials_of: Vec<u32>,
    materials: Vec<Material>,
    textures: Vec<Texture>,
    extra_bounds: Option<Bounds>,
}

impl SceneBuilder {
    /// An empty builder with no materials (material 0 is the default one if none is added).
    pub fn new() -> SceneBuilder {
        SceneBuilder::default()
    }

    /// Adds a vertex and returns its index.
    pub fn vertex(&mut self, p: Vec3, n: Option<Vec3>, uv: Option<Vec2>) -> u32 {
        self.positions.push(p);
        self.normals.push(n);
        self.any_texcoord |= uv.is_some();
        self.texcoords.push(uv);
        (self.positions.len() - 1) as u32
    }

    /// Number of vertices so far.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Adds a triangle of existing vertices with a material index.
    pub fn triangle(&mut self, t: [u32; 3], material: u32) {
        self.triangles.push(t);
        self.materials_of.push(material);
    }

    /// Adds a material and returns its index.
    pub fn material(&mut self, m: Material) -> u32 {
        self.materials.push(m);
        (self.materials.len() - 1) as u32
    }

    /// Adds a texture and returns its index.
    pub fn texture(&mut self, t: Texture) -> TextureId {
        self.textures.push(t);
        (self.textures.len() - 1) as TextureId
    }

    /// Extends the framing bounds beyond the vertices added (e.g. unreferenced OBJ positions).
    pub fn include_in_bounds(&mut self, b: Option<Bounds>) {
        self.extra_bounds = match (self.extra_bounds, b) {
            (Some(a), Some(b)) => Some(Bounds {
                min: a.min.min(b.min),
                max: a.max.max(b.max),
            }),
            (a, None) => a,
            (None, b) => b,
        };
    }

    /// Number of triangles so far.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    /// Finishes the scene with the given lights.
    ///
    /// Normals: none given anywhere gives the faces' own ([`Normals::PerTriangle`]); a
    /// triangle without them among ones with them gets its face normal at three vertices of
    /// its own ([`Normals::PerVertex`]); and where every triangle's three vertex normals are
    /// equal, the scene keeps those, one per triangle ([`Normals::PerTriangle`]).
    pub fn build(mut self, lights: Lights) -> Result<Scene> {
        if self.materials.is_empty() {
            self.materials.push(Material::default());
        }
        let mut bounds = Bounds::of_points(&self.positions);
        if let Some(e) = self.extra_bounds {
            bounds = Some(match bounds {
                Some(b) => Bounds {
                    min: b.min.min(e.min),
                    max: b.max.max(e.max),
                },
                None => e,
            });
        }
        let smooth = |t: &[u32; 3], n: &[Option<Vec3>]| t.iter().all(|&v| n[v as usize].is_some());
        let n_smooth = self
            .triangles
            .iter()
            .filter(|t| smooth(t, &self.normals))
            .count();
        let uv = |v: Option<Vec2>| v.unwrap_or(Vec2::ZERO);
        let (positions, normals, texcoords, triangles) = if n_smooth == 0 {
            let fnrm = face_normals(&self.positions, &self.triangles);
            let tc = self
                .any_texcoord
                .then(|| self.texcoords.iter().map(|&t| uv(t)).collect());
            (
                self.positions,
                Normals::PerTriangle(fnrm),
                tc,
                self.triangles,
            )
        } else {
            // Flat triangles among smooth ones get three vertices of their own.
            let mut pos = self.positions;
            let mut nrm: Vec<Vec3> = self.normals.iter().map(|n| n.unwrap_or(Vec3::Z)).collect();
            let mut tc: Vec<Vec2> = self.texcoords.iter().map(|&t| uv(t)).collect();
            let mut tris = self.triangles;
            for t in tris.iter_mut() {
                if smooth(t, &self.normals) {
                    continue;
                }
                let (a, b, c) = (pos[t[0] as usize], pos[t[1] as usize], pos[t[2] as usize]);
                let f = (b - a).cross(c - a).normalize_or_zero();
                for v in t.iter_mut() {
                    pos.push(pos[*v as usize]);
                    tc.push(tc[*v as usize]);
                    nrm.push(f);
                    *v = (pos.len() - 1) as u32;
                }
            }
            // Three equal corner normals interpolate, and re-normalize, to that normal at every
            // pixel: where every triangle has them (a flat-shaded mesh exported with its
            // normals), the scene is flat, and renders on the paths that take one normal per
            // triangle, which skip the per-pixel interpolation.
            let flat = tris.iter().all(|t| {
                let n = t.map(|v| nrm[v as usize]);
                n[0] == n[1] && n[1] == n[2]
            });
            let normals = if flat {
                Normals::PerTriangle(tris.iter().map(|t| nrm[t[0] as usize]).collect())
            } else {
                Normals::PerVertex(nrm)
            };
            (pos, normals, self.any_texcoord.then_some(tc), tris)
        };
        let triangle_materials = if self.materials_of.iter().all(|&m| m == 0) {
            Vec::new()
        } else {
            self.materials_of
        };
        let scene = Scene {
            positions,
            normals,
            texcoords,
            triangles,
            triangle_materials,
            materials: self.materials,
            textures: self.textures,
            lights,
            bounds,
        };
        scene.validate()?;
        Ok(scene)
    }
}
